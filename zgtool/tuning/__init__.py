"""Cascaded PID tuning on the linearized simulator model (`zgtool tune`): ``zgtool.tuning.tune``.

The package itself imports nothing, so ``zgtool.tuning.defaults`` (cached gains) does not load
python-control."""
