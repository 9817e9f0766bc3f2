"""Topic names, message type names and frame ids of npts_ros, in one place.

The node subscribes and publishes relative names (``floor/imu``: remappable, namespaced);
bags store absolute names, as ``ros2 bag record`` writes them (``/floor/imu``):
:func:`absolute_name` turns one into the other.
"""

from __future__ import annotations

__all__ = [
    'ACCEL_STAMPED_TYPE',
    'CLOCK_TOPIC',
    'CLOCK_TYPE',
    'DIAGNOSTICS_TOPIC',
    'DIAGNOSTIC_ARRAY_TYPE',
    'FLOAT64_MULTI_ARRAY_TYPE',
    'FLOOR_IMU_FRAME_ID',
    'FLOOR_IMU_TOPIC',
    'FLOOR_OUT_TOPIC',
    'IMU_TYPE',
    'MEASURED_IMU_TOPICS',
    'NEONATE_ACCEL_TOPIC',
    'NEONATE_IMU_FRAME_ID',
    'NEONATE_IMU_TOPIC',
    'NEONATE_OPEN_LOOP_TOPIC',
    'NEONATE_OUT_TOPIC',
    'NPTS_ACCEL_TOPIC',
    'NPTS_IMU_FRAME_ID',
    'NPTS_IMU_TOPIC',
    'NPTS_OUT_TOPIC',
    'OUTPUT_FRAME_ID',
    'PSD_TOPIC',
    'absolute_name',
    'topic_name_problem',
]

# --- message types ---------------------------------------------------------------------------

IMU_TYPE = 'sensor_msgs/msg/Imu'
ACCEL_STAMPED_TYPE = 'geometry_msgs/msg/AccelStamped'
FLOAT64_MULTI_ARRAY_TYPE = 'std_msgs/msg/Float64MultiArray'
DIAGNOSTIC_ARRAY_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'

# --- topics (relative, as the node uses them) ------------------------------------------------

#: The estimator's input: the floor IMU (preferred when a bag's IMU topic is chosen).
FLOOR_IMU_TOPIC = 'floor/imu'
#: Measured counterparts of the predictions: IMUs at the stretcher's centre of mass and at
#: the manikin's chest.
NPTS_IMU_TOPIC = 'npts/imu'
NEONATE_IMU_TOPIC = 'neonate/imu'
MEASURED_IMU_TOPICS = (NPTS_IMU_TOPIC, NEONATE_IMU_TOPIC)
#: The predictions (geometry_msgs/msg/AccelStamped, one per accepted sample).
NPTS_ACCEL_TOPIC = 'npts/accel'
NEONATE_ACCEL_TOPIC = 'neonate/accel'
#: The open-loop neonate beside the Kalman-filtered one (estimation.mode kalman only).
NEONATE_OPEN_LOOP_TOPIC = 'neonate/accel_open_loop'
#: The rolling PSD (std_msgs/msg/Float64MultiArray).
PSD_TOPIC = 'psd'
#: Absolute by convention (diagnostic_aggregator and rqt read /diagnostics).
DIAGNOSTICS_TOPIC = '/diagnostics'
#: Simulation time (rosgraph_msgs/msg/Clock), absolute as ROS requires.
CLOCK_TOPIC = '/clock'


def absolute_name(topic: str) -> str:
    """The topic name with one leading slash, as bags store it."""
    return '/' + topic.lstrip('/')


# --- topic name rules (ROS 2, without rclpy) --------------------------------------------------

#: Longest fully qualified topic name rmw accepts (``RMW_TOPIC_MAX_NAME_LENGTH``).
MAX_TOPIC_NAME_LENGTH = 255 - 8
_DIGITS = '0123456789'


def topic_name_problem(name: str) -> str | None:
    """
    Why ROS 2 would refuse ``name`` as a topic name, or None (checked without rclpy).

    The rules of rcl's ``rcl_validate_topic_name`` (a name as given: relative or absolute,
    ``~`` first and followed by ``/``, ``{substitutions}`` of alphanumerics and ``_``; only
    alphanumerics, ``_`` and ``/``; not ending in ``/``; no token starting with a digit)
    and those of rmw's ``rmw_validate_full_topic_name`` that no namespace can change (no
    repeated ``/``; at most :data:`MAX_TOPIC_NAME_LENGTH` characters).

    :returns: one line with the rule broken and where, e.g. ``"must not contain repeated
        '/' (at character 5 of 'bad//name')"``.
    """
    def at(index: int, rule: str) -> str:
        return f'{rule} (at character {index + 1} of {name!r})'

    if not name:
        return 'must not be empty'
    if name[0] in _DIGITS:
        return at(0, 'a name token must not start with a number')
    if name.endswith('/'):
        return at(len(name) - 1, "must not end with '/'")
    brace: int | None = None
    for i, char in enumerate(name):
        if char.isascii() and char.isalnum():
            if char in _DIGITS and brace is not None and i == brace + 1:
                return at(i, 'a substitution must not start with a number')
        elif char == '_':
            pass
        elif char == '/':
            if brace is not None:
                return at(i, "a substitution may hold alphanumerics and '_' only")
        elif char == '~':
            if i != 0:
                return at(i, "'~' may only be the first character")
        elif char == '{':
            if brace is not None:
                return at(i, "a substitution may hold alphanumerics and '_' only")
            brace = i
        elif char == '}':
            if brace is None:
                return at(i, "must not have unmatched curly braces '{}'")
            brace = None
        else:
            return at(i, "must not contain characters other than alphanumerics, '_', '/', "
                         "'~', '{' or '}'")
    if brace is not None:
        return at(brace, "must not have unmatched curly braces '{}'")
    for i in range(len(name) - 1):
        if name[i] == '/' and name[i + 1] == '/':
            return at(i + 1, "must not contain repeated '/'")
        if name[i] == '/' and name[i + 1] in _DIGITS:
            return at(i + 1, 'a name token must not start with a number')
    if name[0] == '~' and len(name) > 2 and name[1] != '/':     # rcl lets '~x' through
        return at(1, "'~' must be followed by '/'")
    if len(absolute_name(name)) > MAX_TOPIC_NAME_LENGTH:
        return f'is {len(name)} characters, longer than ROS allows ({MAX_TOPIC_NAME_LENGTH})'
    return None


# --- topics as bags store them (absolute) ----------------------------------------------------

#: Topics of the replay's output bag.
FLOOR_OUT_TOPIC = absolute_name(FLOOR_IMU_TOPIC)
NPTS_OUT_TOPIC = absolute_name(NPTS_ACCEL_TOPIC)
NEONATE_OUT_TOPIC = absolute_name(NEONATE_ACCEL_TOPIC)

# --- frame ids -------------------------------------------------------------------------------

#: frame_id of the predicted accelerations: the vehicle frame (REP 103: x forward, z up).
OUTPUT_FRAME_ID = 'base_link'
#: frame_ids of the simulated IMUs (``synth``).
FLOOR_IMU_FRAME_ID = 'floor_imu'
NPTS_IMU_FRAME_ID = 'npts_imu'
NEONATE_IMU_FRAME_ID = 'neonate_imu'
