"""Which content coding of a file to send, from the request's `Accept-Encoding` (RFC 9110, section 12.5.3).

The server never compresses while it answers: the build writes `.br` and `.gz` siblings of web/dist's files
(web/build/precompressPlugin.js) and the set-up writes the models' into a folder keyed by their content
(scripts/setup.mjs). This module only chooses among what is there.
"""

# The codings the server has files for, best first (brotli is the smaller), with their files' suffixes.
SUFFIXES = {"br": ".br", "gzip": ".gz"}
IDENTITY = "identity"


def accepted(accept_encoding: str | None) -> dict[str, float]:
    """Each coding the header names, with its weight (`q`, 1 when absent; a malformed weight counts as 0)."""
    weights: dict[str, float] = {}
    for item in (accept_encoding or "").split(","):
        coding, *parameters = (part.strip() for part in item.split(";"))
        if not coding:
            continue
        weight = 1.0
        for parameter in parameters:
            name, _, value = parameter.partition("=")
            if name.strip().lower() == "q":
                try:
                    weight = min(max(float(value), 0.0), 1.0)
                except ValueError:
                    weight = 0.0
        weights[coding.lower()] = weight
    return weights


def choose(accept_encoding: str | None, available: list[str]) -> str:
    """The coding to send among `available` (names of SUFFIXES) and identity.

    No header means the client asked for nothing, so identity (most clients that decode send the header).
    The highest weight wins; `*` weighs every coding the header does not name; weight 0 refuses; on equal
    weights the smaller file wins (brotli, then gzip, then identity). Identity is sent when nothing else is
    acceptable, even if the header refuses it too: any client can read it, which a 406 would not help.
    """
    if accept_encoding is None:
        return IDENTITY
    weights = accepted(accept_encoding)
    default = weights.get("*", 0.0)
    best, best_weight = IDENTITY, 0.0
    for coding in (*available, IDENTITY):
        weight = weights.get(coding, default if coding != IDENTITY else max(default, 0.001))
        if weight > best_weight:
            best, best_weight = coding, weight
    return best
