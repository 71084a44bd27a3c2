"""Shipped results of long computations that ``bimanual reproduce`` reports but does not rerun
(each file names the command that produced it)."""
