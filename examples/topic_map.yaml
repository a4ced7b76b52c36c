# Topic map for `tortoise import rosbag BAG --topics topic_map.yaml --out LOG`.
# It says which topic of the bag is which Tortoise sensor. Start from the output of
# `tortoise import rosbag BAG --list` (topic names, types, counts). docs/rosbag.md explains
# every key; keys not needed by your bag can be left out. Topic entries are either a topic name
# or a mapping with `topic:` and options.

format: tortoise-topic-map/1        # optional; guards against maps for another version

# Class names of the log, index = class id. They must match the classifiers you will train or
# load (the bag itself does not know them).
terrain_names: [sand, rock, grass]

# Which time stamps to use: `header` = each message's header.stamp (the capture time; default),
# `receive` = the bag's record time. AudioData has no header and always uses the record time.
stamps: header

# Message definitions for ROS 2 bags that embed none (recorded before Iron); ROS 1 bags and
# newer ROS 2 bags carry their own. One of rosbags' stores: ros2_humble, ros2_jazzy, ros1_noetic, ...
typestore: ros2_humble

# --- forward stereo camera -------------------------------------------------------------------
colour: /cam/left/image_rect_color        # sensor_msgs/Image or CompressedImage, rectified, 8-bit
depth: /cam/depth/image_rect              # z-depth registered to colour: 16UC1 (mm) or 32FC1 (m)
# depth: {topic: /cam/depth, scale_m: 0.0001}   # a 16-bit depth in other units (here 0.1 mm)
# right: /cam/right/image_rect_color      # instead of depth: rectified right image (raw stereo);
# right_camera_info: /cam/right/camera_info   #   baseline from its P[3] = -fx * baseline
# stereo: {numDisparities: 128, blockSize: 5}  #   SGBM parameters, see docs/stereo.md
camera_info: /cam/left/camera_info        # sensor_msgs/CameraInfo: size and P (or K) of the colour camera

frames:
  pairing_tolerance_s: 0.02   # a colour image and its depth/right image may differ this much in time
  period_s: 2.0               # keep at most one frame every 2 s (the agent's stereo period); omit = keep all

camera:
  # Where the camera sits on the body (x forward, y left, z up; origin at the centre of the
  # wheel contact rectangle on the ground). Either `mount` (position + pitch down) ...
  mount: {xyz_m: [0.35, 0.0, 0.90], pitch_down_deg: 25.0}
  # ... or the full 4x4 camera-to-body transform (camera frame: OpenCV x right, y down, z forward):
  # T_body_camera: [[0, 0, 1, 0.35], [-1, 0, 0, 0], [0, -1, 0, 0.9], [0, 0, 0, 1]]
  # ... or from the bag's static transforms (body frame at ground level, e.g. base_footprint):
  # tf: {topic: /tf_static, body_frame: base_footprint}   # camera frame: CameraInfo header.frame_id
  # baseline_m: 0.12          # stereo baseline, overrides right_camera_info
  # intrinsics: {width_px: 640, height_px: 480, fx_px: 525, fy_px: 525, cx_px: 319.5, cy_px: 239.5}
  #                           # use these instead of camera_info (bags without CameraInfo)

# --- tilt and heading rate ---------------------------------------------------------------------
imu:
  topic: /imu/data            # sensor_msgs/Imu in the body frame (REP 103)
  roles: [tilt, heading]      # tilt = roll/pitch from orientation; heading = angular_velocity.z
                              # (add `vibration` to use this IMU as the vibration sensor too)
  # R_body_imu: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]   # IMU axes (columns) in the body frame, if not aligned
telemetry_hz: 25.0            # telemetry.csv rate: tilt, heading rate and wheel rates are resampled to it
# telemetry_fill: {yaw_rate_rad_s: 0.0}   # a constant for a telemetry column with no topic (say so explicitly)

# --- vibration: a contact microphone (audio_common_msgs) or a high-rate IMU -------------------
vibration:
  topic: /audio/audio         # audio_common_msgs/AudioData (or AudioDataStamped): raw PCM chunks
  sample_rate_hz: 44100       # AudioData carries no rate: give it here ...
  # info_topic: /audio/audio_info   # ... or read rate, channels and format from audio_common_msgs/AudioInfo
  channels: 1                 # interleaved channels in each chunk
  sample_format: S16LE        # U8, S16LE, S32LE, F32LE or F64LE (raw PCM; mp3 coding is not supported)
  channel_names: [mic]        # names in the log (default: mic, or mic0, mic1, ...)
  max_gap_s: 0.25             # chunks further off the running sample clock than this are an error (dropped audio)
  # For a high-rate IMU instead: topic: /imu/raw, sample_rate_hz: 1000,
  #   axes: [linear_acceleration.z], scale: 160.0 (full scale in m/s^2)

# --- position fixes ---------------------------------------------------------------------------------
odometry: /odom               # nav_msgs/Odometry; sigma from its pose covariance when set
# pose: {topic: /vo/pose, sigma_m: 0.05}   # or geometry_msgs/PoseStamped / PoseWithCovarianceStamped
fixes:
  frame: initial_heading      # world x along the first heading, origin at the first fix (or as_recorded)
  sigma_m: 0.05               # sigma of fixes whose message has no covariance

# --- wheel encoders ---------------------------------------------------------------------------
joint_states:
  topic: /joint_states        # sensor_msgs/JointState
  # the wheel joints, one per rover wheel, in the rover's wheel order (rover.wheel_names below)
  joints: [front_left_wheel_joint, front_right_wheel_joint, rear_left_wheel_joint, rear_right_wheel_joint]
  signs: [1, -1, 1, -1]       # flip joints that turn backwards when the rover drives forwards
  source: auto                # velocity field when filled, else differentiated positions

# --- rover geometry: fields of agent.rover.RoverGeometry overriding the reference rover ------
rover:
  wheel_radius_m: 0.10
  wheel_names: [front_left, front_right, rear_left, rear_right]
  wheel_positions_m: [[0.30, 0.25, 0.0], [0.30, -0.25, 0.0], [-0.30, 0.25, 0.0], [-0.30, -0.25, 0.0]]
  vibration_wheel: front_right  # the wheel carrying the contact microphone

# Free notes copied into the log's manifest (provenance.user).
provenance:
  site: Wingaersheek beach
  operator: your name
