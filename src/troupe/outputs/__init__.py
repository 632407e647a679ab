"""What a dance becomes: the dance file itself (:mod:`troupe.outputs.choreography`, the ``.npz``
contract), video (:mod:`~troupe.outputs.render`, :mod:`~troupe.outputs.camera`), the browser viewer
(:mod:`~troupe.outputs.viewer`), figures (:mod:`~troupe.outputs.plots`), exports other tools open
(:mod:`troupe.outputs.export`: BVH, glTF, the AIOZ-GDance pickle) and the dancers' colours
(:mod:`~troupe.outputs.palette`).

May import: the top-level modules and :mod:`troupe.music`.
"""
