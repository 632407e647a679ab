"""Facts shared across troupe that belong to no single module.

Joint facts live in :mod:`troupe.skeleton`, the frame-vector layout in
:mod:`troupe.motion`, the music feature layout in :mod:`troupe.music.audio`.
"""

#: Default motion frame rate (frames per second). AIOZ-GDance is 30 fps.
FPS = 30

#: Units and axes used everywhere: metres, y up, the floor is the plane y = 0. UP is the index of the
#: up axis in a position (x, y, z); HORIZONTAL the indices of the floor plane's axes.
UP = 1
HORIZONTAL = (0, 2)

#: Default limits that keep one run's time and memory bounded; each can be raised with a flag
#: (``troupe generate --max-seconds / --max-dancers``) or a keyword of the same name.
MAX_MUSIC_SECONDS = 1800.0  # 30 minutes of music
MAX_DANCERS = 10_000

#: Dancers decoded at once by ``troupe generate`` (at most; a colour class of the neighbour graph may be
#: smaller; ``--batch``). The model's activations grow with it: with the paper preset, 64 instead of 32 raised
#: peak memory from about 1.45 to 1.75-2.0 GB at 300 dancers, and bought no speed (7 680 frame rows per matrix
#: product already fill the cores).
DECODE_BATCH = 32

#: The largest sampling temperature accepted (``troupe generate --temperature``); beyond it the
#: sampled phase shifts are noise.
MAX_TEMPERATURE = 3.0

#: How much of their sampled style a group's dancers share by default (``troupe generate
#: --unison``): the correlation between two dancers' prior draws. 0 is the paper's independent
#: draws; 0.9, what the training groups' posteriors show, brings GMC to the data's but raises FID_k
#: on every benchmark set (checkpoints/README.md, "Sampling").
DEFAULT_UNISON = 0.0

#: Beat snapping (:mod:`troupe.generate.beat_snap`) moves a kinematic beat at most this far (s) to reach a music beat.
MAX_SHIFT_S = 0.15

#: Audio sampled below this rate (Hz) carries no music the features can use.
MIN_SAMPLE_RATE = 4000

#: The shortest music (seconds) troupe takes: below it there is no beat to dance to, and the
#: feature analysis windows (up to 2048 samples) outgrow the signal.
MIN_MUSIC_SECONDS = 1.0

#: The fastest a dancer may travel between two keyframes (m/s, the straight-line distance over the
#: interval; a jog, where a sprinter runs 10): keyframes that need more are refused (:mod:`troupe.generate.keyframes`).
MAX_TRAVEL_SPEED = 3.0
#: The mean speed (m/s) of the farthest dancer in a move that ``--formations`` builds, at most: a
#: walk. The moves ease in and out (smoothstep), so the fastest moment is 1.5 times it (1.2 m/s),
#: leaving room for the dancer's own travel within the 1.5 m/s that a dancer not told otherwise by
#: keyframes never exceeds over a second (at 1.0, 64 dancers reached 1.56 m/s: tests/generate/test_keyframes.py).
FORMATION_SPEED = 0.8
#: Seconds between ``--formations``' changes when ``--every`` is not given.
FORMATION_EVERY_S = 8.0
#: ``--every sections``: about one section change per this many seconds of music
#: (:func:`troupe.generate.keyframes.section_times`; music under 1.5 times it is one section).
SECTION_S = 12.0

#: The largest random seed accepted (every command's ``--seed``, the web form's): seeds are 0 to
#: 2**32 - 1, what numpy's and torch's generators all take.
MAX_SEED = 2**32 - 1

#: The largest video side (pixels) ``troupe render --width / --height`` accepts: one frame is
#: width x height x 4 bytes in memory (64 MB at 4096 x 4096).
MAX_VIDEO_SIDE = 4096

#: The most groups ``troupe data synth`` / ``data build`` make in one dataset (``--groups``; the paper's
#: AIOZ-GDance has 16.7 k): a bound that keeps a typo from filling the disk.
MAX_GROUPS = 100_000
