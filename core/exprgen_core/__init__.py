"""What the server and the training package share: where things live, the errors the command line prints, the
vocabulary of expressions and methods, models/manifest.json, and the `exprgen` command line that assembles
the commands both register. It imports neither of them."""
