"""The design revision of `zgtool tune`'s gain choice: part of the key under which tuned gains are
cached per vehicle content (zgtool.tuning.defaults), bumped whenever the choice changes so cached
gains are re-tuned. Its own module, so that reading cached gains imports no python-control."""

DESIGN_REVISION = "zero-g-3"
