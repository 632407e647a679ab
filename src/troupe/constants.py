"""Facts shared across troupe that belong to no single module.

Joint facts live in :mod:`troupe.skeleton`, the frame-vector layout in
:mod:`troupe.motion`, the music feature layout in :mod:`troupe.audio`.
"""

#: Default motion frame rate (frames per second). AIOZ-GDance is 30 fps.
FPS = 30

#: Units and axes used everywhere: metres, y up, the floor is the plane y = 0.
UP_AXIS = 1

#: Default limits that keep one run's time and memory bounded; each can be raised with a flag
#: (``troupe generate --max-seconds / --max-dancers``) or a keyword of the same name.
MAX_MUSIC_SECONDS = 1800.0  # 30 minutes of music
MAX_DANCERS = 10_000

#: The largest sampling temperature accepted (``troupe generate --temperature``); beyond it the
#: sampled phase shifts are noise.
MAX_TEMPERATURE = 3.0

#: How much of their sampled style a group's dancers share by default (``troupe generate
#: --unison``): the correlation between two dancers' prior draws. 0 is the paper's independent
#: draws; 0.9, what the training groups' posteriors show, brings GMC to the data's but raises FID_k
#: on every benchmark set (checkpoints/README.md, "Sampling").
DEFAULT_UNISON = 0.0

#: Audio sampled below this rate (Hz) carries no music the features can use.
MIN_SAMPLE_RATE = 4000


#: The fastest a dancer may travel between two keyframes (m/s, the straight-line distance over the
#: interval; a jog, where a sprinter runs 10): keyframes that need more are refused (:mod:`troupe.keyframes`).
MAX_TRAVEL_SPEED = 3.0
