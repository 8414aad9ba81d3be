"""From a human face to every character's rig (paper sections 4.2 to 4.2.2): the export of the networks
exprgen.stages trains, the transfer they make, and its evaluation."""
