# One block of binaural audio heard by the agent: the simulator's two ears, or a real robot's
# binaural (two-microphone, head-mounted) array.
#
# Layout: PLANAR float32 samples, all of channel 0 (left ear) first, then all of channel 1
# (right ear):  data = [l_0 .. l_{N-1}, r_0 .. r_{N-1}],  N = samples_per_channel.
# In NumPy: np.asarray(msg.data, np.float32).reshape(msg.channels, msg.samples_per_channel).
#
# Mapping to audio_common_msgs (AudioStamped + AudioInfo, which carry INTERLEAVED samples
# [l_0, r_0, l_1, r_1, ...]): AudioInfo.sample_rate = sample_rate, AudioInfo.channels =
# channels, AudioInfo.sample_format = "F32LE"; interleaved = data.reshape(channels, N).T.ravel().
# A converter only has to transpose; no resampling or scaling is involved.
#
# The simulator publishes one block per low-level step: 1 s of audio (N = sample_rate) stamped
# with the sim time of the step (step k -> k seconds), so the stamp identifies the observation
# that an action answers.

std_msgs/Header header           # stamp: time of the first sample of the block (sim time of the
                                 # step in simulation); frame_id: the head frame, midway between
                                 # the ears, x forward / y left / z up (REP-103), e.g. "base_link"

uint8 CHANNEL_LEFT = 0
uint8 CHANNEL_RIGHT = 1

uint32 sample_rate               # samples per second per channel [Hz], e.g. 16000
uint8 channels                   # number of channels; 2 for binaural (left, right)
uint32 samples_per_channel       # N; len(data) == channels * samples_per_channel
float32[] data                   # planar samples, linear full scale (1.0 = full scale, no unit),
                                 # channel-major as described above
