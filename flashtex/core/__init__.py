"""The bottom layer: what every other layer of :mod:`flashtex` uses, importing nothing of it.

* :mod:`~flashtex.core.checks`: argument checks with messages that name what came.
* :mod:`~flashtex.core.settings`: settings declared once, with their range, tooltip and paper value.
* :mod:`~flashtex.core.devices`: device names as tensors report them.
* :mod:`~flashtex.core.draws`: the small random draws of a run, from one CPU generator.
* :mod:`~flashtex.core.color`: the sRGB transfer function.
* :mod:`~flashtex.core.paths`: user file names kept inside their folder.
* :mod:`~flashtex.core.budget`: memory estimates made before a heavy step allocates.
* :mod:`~flashtex.core.preview`: conversions for previews shown while a node runs.
* :mod:`~flashtex.core.batch_files`: which server files a batch run may clean up.
* :mod:`~flashtex.core.torch_version`: the oldest torch the pack runs on, checked at load.
"""
