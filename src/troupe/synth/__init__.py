"""Data troupe makes itself: synthetic music (:mod:`troupe.synth.music_synth`), the procedural
choreographer with its move vocabulary (:mod:`troupe.synth.choreo_synth`, :mod:`troupe.synth.moves`,
:mod:`troupe.synth.performer`, :mod:`troupe.synth.leg_ik`), the synthetic dataset writer
(:mod:`troupe.synth.dataset`, ``troupe data synth``) and datasets built from unpaired mocap and music
(:mod:`troupe.synth.build`, :mod:`troupe.synth.beat_warp`, ``troupe data build``). Everything is
written in the AIOZ-GDance layout that :mod:`troupe.data` reads.

May import: the top-level modules, :mod:`troupe.music`, :mod:`troupe.data`, :mod:`troupe.outputs`,
:mod:`troupe.metrics` and :mod:`troupe.generate` (the kinematic beats of beat snapping).
"""
