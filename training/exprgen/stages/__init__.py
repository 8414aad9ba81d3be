"""Training, as a list of stages: one file per network's stage (exprgen.stages.stage.Stage), ordered by
exprgen.stages.pipeline; the networks themselves (the nn.Modules) are exprgen.networks'."""
