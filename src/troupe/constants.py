"""Facts shared across troupe that belong to no single module.

Joint facts live in :mod:`troupe.skeleton`, the frame-vector layout in
:mod:`troupe.motion`, the music feature layout in :mod:`troupe.audio`.
"""

#: Default motion frame rate (frames per second). AIOZ-GDance is 30 fps.
FPS = 30

#: Units and axes used everywhere: metres, y up, the floor is the plane y = 0.
UP_AXIS = 1
