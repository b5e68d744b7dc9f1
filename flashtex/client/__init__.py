"""The client side of the pack: texture meshes through ComfyUI servers, one or thousands.

Standard library only (Ray optional, for ``queue --ray``): nothing here imports torch or
ComfyUI. One concept a module: :mod:`~.jobs` (jobs files), :mod:`~.workflow` (API graphs and
their patching), :mod:`~.names` (job ids, file names), :mod:`~.manifest`, :mod:`~.http` (the
ComfyUI HTTP API), :mod:`~.progress` (its websocket), :mod:`~.model_files`,
:mod:`~.node_defs` (a node as the frontend builds it), :mod:`~.server` (starting ComfyUI),
:mod:`~.single_job` (one job on one server), :mod:`~.batch` (a jobs file run on a backend),
:mod:`~.local` and :mod:`~.ray_queue` (the backends), :mod:`~.report` (progress output),
:mod:`~.texture` and :mod:`~.cli` (the commands).
"""
