"""The writers' jobs: one module per writer with its work unit and the :class:`Job` around it.

Each writer's module registers it after its unit (:func:`demon_data.writers.register_writer`),
and the registry finds every module here. A command parses its options into the writer's typed
parameters and calls its module's ``job(...)``; the executor (:mod:`demon_data.executors`) runs
the unit function on any backend. Every module
here imports without Blender: the rendering units render through the renderer interface
(:mod:`demon_data.scenes.renderer`), whose Blender side imports bpy on first use.

- :mod:`.renderers`: the renderer each engine of the render settings names (:func:`renderer_for`,
  and for real .blend scenes :func:`scene_file_renderer_for`);
- :mod:`.raycasters`: the synth and triangle ray casters behind that interface;
- :mod:`.synth`: ``synth``, one procedural scene per unit, ray-cast in torch;
- :mod:`.scenes11`: ``render-scenes11``, one sampled scene per unit, rendered in Blender;
- :mod:`.blendswap`: ``render-blendswap``, a block of pairs of one annotated .blend per unit;
- :mod:`.video`: ``filter-sun3d``, ``filter-rgbd`` (any registered video source), one sequence per unit;
- :mod:`.colmap`: ``filter-colmap``, one camera group of a COLMAP model per unit;
- :mod:`.nyu`: ``select-nyu``, one labeled frame per unit;
- :mod:`.h5_import`: ``import-h5``, a run of groups of one DeMoN h5 file per unit.
"""
