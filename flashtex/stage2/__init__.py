"""FlashTex stage 2: train a texture field on reference views, with score distillation optional.

* :mod:`~flashtex.stage2.train`: ``train_texture``, the one call the node and the demo make.
* :mod:`~flashtex.stage2.loop`: ``optimize_field``, the Adam loop over loss terms.
* :mod:`~flashtex.stage2.config`, :mod:`~flashtex.stage2.context`, :mod:`~flashtex.stage2.schedule`:
  the run's settings, what a term sees at a step, and when each kind of term runs.
* Terms: :mod:`~flashtex.stage2.reconstruction`, :mod:`~flashtex.stage2.regularisers`,
  :mod:`~flashtex.stage2.priors`, :mod:`~flashtex.stage2.fill`, :mod:`~flashtex.stage2.noise_level`,
  :mod:`~flashtex.stage2.sds`.
* :mod:`~flashtex.stage2.init_from_colors`: start a field from a file's own colours.
* :mod:`~flashtex.stage2.part_materials`: one material a part, the start of a reconstruction and
  the term that holds it (:class:`~flashtex.stage2.part_materials.PartAnchorTerm`).

Imports every layer below it; :mod:`flashtex.client` and the nodes sit above.
"""
