"""troupe: music to 3D group dance for any number of dancers (PDVAE).

The packages are the stages a dance goes through, each importing only the stages before it
(``tests/test_layout.py`` holds the rule):

=================  =====================================================================  =========================
package            role                                                                    may import (besides the
                                                                                           top-level modules)
=================  =====================================================================  =========================
``music``          audio in: music features, beat tracking, the feature cache              --
``data``           readers of real datasets (AIOZ-GDance, AIST++, BVH), training windows   music
``outputs``        the dance file (:class:`~troupe.outputs.choreography.Choreography`)     music
                   and what is made of it: video, viewer, figures, BVH / glTF exports
``metrics``        the field's metrics on joints, the evaluation of files, baselines       music, data, outputs
``model``          PDVAE: encoder, prior, decoder, global motion predictor, losses         music, metrics
``train``          the training loop, its logs, and checkpoint files                      music, data, metrics,
                                                                                           model
``generate``       music -> dance: windows, sampling, placement, foot locking, snapping    music, data, outputs,
                                                                                           metrics, model, train
``synth``          data troupe makes itself: synthetic music, the choreographer, mocap     music, data, outputs,
                   datasets (``troupe data synth`` / ``build``)                            metrics, generate
``serve``          the web app                                                             every stage but cli
``cli``            the command line                                                        every stage
=================  =====================================================================  =========================

The top-level modules hold the facts every stage shares and import no package: the skeleton
(``skeleton``), the frame-vector layout (``motion``), frame rate and limits (``constants``),
configuration (``config``), errors (``errors``), crash-safe files (``fileio``), scratch memory
for huge dances (``spill``) and the dancers' start places (``start_positions``).
"""

__version__ = "0.1.0"
