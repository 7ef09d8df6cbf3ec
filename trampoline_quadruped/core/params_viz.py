"""Parameter tables of ``state_publisher`` and ``foxglove_server`` (added to NODE_SPECS)."""
from .param_spec import ParamSpec
from .params_recording import CONTRACT_TOPICS

STATE_PUBLISHER = (
    ParamSpec('robot_config', '', 'path of robot.yaml the URDF is generated from (the numbers '
              'the twin and the IK use); empty = the shipped config/robot.yaml', kind='string',
              read_only=True),
    ParamSpec('rate_divider', 1, 'use every n-th /joint_states, /sim/odom, /imu/data and '
              '/foot_contacts message (1 = all, 200 Hz); the stamps stay those of the used '
              'messages', '', 1, 100, kind='int', read_only=True),
    ParamSpec('odom', True, "publish odom -> base_link from /sim/odom (the twin's ground "
              'truth)', kind='bool', read_only=True),
    ParamSpec('viz_topics', True, 'publish /viz/attitude_deg and /viz/on_ground (the scalar '
              "series of the Foxglove layout's Fig. 10 plots)", kind='bool', read_only=True),
    ParamSpec('imu_frame_id', 'imu_link', 'child of the static base_link -> IMU transform '
              '(identity: the IMU axes are the body axes)', kind='string', read_only=True),
    ParamSpec('republish_period', 0.5, 'check this often for new subscribers of '
              '/robot_description and /tf_static and send the latched message again (for '
              'subscribers that are not transient local)', 's', 0.05, 60.0, read_only=True),
)

FOXGLOVE_SERVER = (
    ParamSpec('address', '127.0.0.1', 'address the Foxglove WebSocket server binds to '
              '(0.0.0.0 = every interface: only on a trusted network)', kind='string',
              read_only=True),
    ParamSpec('port', 8765, 'TCP port of the server (0 = any free port, logged)', '', 0,
              65535, kind='int', read_only=True),
    ParamSpec('topics', list(CONTRACT_TOPICS), "topics to serve; ['all'] = every topic on "
              'the graph, also later ones', kind='string_array', read_only=True),
    ParamSpec('derive_tf', 'auto', 'serve /tf and /tf_static computed here from '
              '/joint_states, /sim/odom and /robot_description: auto = when tf2_msgs is not '
              'installed (no node can publish it), always, never', kind='string',
              choices=('auto', 'always', 'never'), read_only=True),
    ParamSpec('discovery_period', 0.5, 'how often new topics on the graph are looked for',
              's', 0.05, 60.0, read_only=True),
)

TABLES = {'state_publisher': STATE_PUBLISHER, 'foxglove_server': FOXGLOVE_SERVER}
