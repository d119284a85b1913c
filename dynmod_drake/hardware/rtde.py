"""The RTDE protocol (version 2) as a UR controller speaks it on port 30004:
framing, the field names and types it knows, and recipes that pack and
unpack data packages. Pure functions and small classes, no sockets (the
server is :mod:`.ursim`); docs/ur_rtde_protocol.md describes the protocol.

A message is ``uint16 size`` (the 3-byte header included), ``uint8 type``,
then the payload; every number is big-endian. A recipe is a list of field
names with their types; a data package is ``uint8 recipe_id`` then the
fields in the recipe's order."""
import struct

REQUEST_PROTOCOL_VERSION = 86      # "V"
GET_URCONTROL_VERSION = 118        # "v"
TEXT_MESSAGE = 77                  # "M"
DATA_PACKAGE = 85                  # "U"
SETUP_OUTPUTS = 79                 # "O"
SETUP_INPUTS = 73                  # "I"
START = 83                         # "S"
PAUSE = 80                         # "P"
PROTOCOL_VERSION = 2

HEADER = struct.Struct(">HB")

# type name -> struct format of one value
TYPES = {"BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
         "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I"}
NOT_FOUND = "NOT_FOUND"
IN_USE = "IN_USE"


def _fields(kind, names):
    return {name: kind for name in names.split()}


# Output fields: name -> type (the subset of UR's RTDE guide this controller serves),
# and the first controller versions that have the version-dependent ones.
OUTPUTS = {
    "timestamp": "DOUBLE",
    **_fields("VECTOR6D", "target_q target_qd target_qdd target_current target_moment actual_q actual_qd "
                          "actual_current joint_control_output actual_TCP_pose actual_TCP_speed actual_TCP_force "
                          "target_TCP_pose target_TCP_speed joint_temperatures actual_joint_voltage "
                          "payload_inertia ft_raw_wrench actual_current_as_torque"),
    **_fields("UINT64", "actual_digital_input_bits actual_digital_output_bits"),
    **_fields("DOUBLE", "actual_execution_time speed_scaling target_speed_fraction actual_momentum "
                        "actual_main_voltage actual_robot_voltage actual_robot_current standard_analog_input0 "
                        "standard_analog_input1 standard_analog_output0 standard_analog_output1 io_current "
                        "tool_analog_input0 tool_analog_input1 tool_output_current tool_temperature "
                        "tcp_force_scalar payload"),
    **_fields("INT32", "robot_mode safety_mode safety_status tool_output_voltage"),
    "joint_mode": "VECTOR6INT32",
    **_fields("VECTOR3D", "actual_tool_accelerometer payload_cog"),
    **_fields("UINT32", "runtime_state robot_status_bits safety_status_bits analog_io_types tool_mode "
                        "tool_analog_input_types output_bit_registers0_to_31 output_bit_registers32_to_63 "
                        "input_bit_registers0_to_31 input_bit_registers32_to_63 script_control_line"),
    **{f"output_bit_register_{i}": "BOOL" for i in range(64, 128)},
    **{f"input_bit_register_{i}": "BOOL" for i in range(64, 128)},
    **{f"{io}_int_register_{i}": "INT32" for io in ("output", "input") for i in range(48)},
    **{f"{io}_double_register_{i}": "DOUBLE" for io in ("output", "input") for i in range(48)},
}
# name -> {major: (minor, bugfix)}: the field exists from that version of the major
# (a major missing from the dict: not on that series)
SINCE = {
    "payload": {3: (11, 0), 5: (5, 1)},
    "payload_cog": {3: (11, 0), 5: (5, 1)},
    "payload_inertia": {3: (15, 0), 5: (11, 0)},
    "ft_raw_wrench": {5: (9, 0)},
    "actual_current_as_torque": {5: (23, 0)},
    "safety_status": {5: (4, 0)},
}

# Input fields a client may write: name -> type
INPUTS = {
    **{f"input_int_register_{i}": "INT32" for i in range(48)},
    **{f"input_double_register_{i}": "DOUBLE" for i in range(48)},
    **{f"input_bit_register_{i}": "BOOL" for i in range(64, 128)},
    **_fields("UINT32", "input_bit_registers0_to_31 input_bit_registers32_to_63 speed_slider_mask"),
    "speed_slider_fraction": "DOUBLE",
    "external_force_torque": "VECTOR6D",
    **_fields("UINT8", "standard_digital_output_mask standard_digital_output configurable_digital_output_mask "
                       "configurable_digital_output tool_digital_output_mask tool_digital_output "
                       "standard_analog_output_mask standard_analog_output_type"),
    **_fields("DOUBLE", "standard_analog_output_0 standard_analog_output_1"),
}


def output_type(name, version):
    """The type of an output field on a controller of ``version`` (major,
    minor, bugfix, ...), or NOT_FOUND."""
    kind = OUTPUTS.get(name)
    since = SINCE.get(name)
    if kind is None or since is not None and (version[0] not in since or tuple(version[1:3]) < since[version[0]]):
        return NOT_FOUND
    return kind


class Malformed(ValueError):
    """A client's message that cannot be read as its type says."""


def unpack_from(fmt, payload):
    """``struct.unpack_from``; a payload too short for ``fmt`` is :class:`Malformed`."""
    try:
        return struct.unpack_from(fmt, payload)
    except struct.error as e:
        raise Malformed(f"{len(payload)} bytes where {struct.calcsize(fmt)} are read ({e})") from None


def message(kind, payload=b""):
    """One framed message."""
    return HEADER.pack(HEADER.size + len(payload), kind) + payload


class Framer:
    """Bytes from a stream in, whole messages (type, payload) out."""

    def __init__(self):
        self._buffer = bytearray()

    def feed(self, data):
        self._buffer += data
        out = []
        while len(self._buffer) >= HEADER.size:
            size, kind = HEADER.unpack_from(self._buffer)
            if size < HEADER.size:
                raise Malformed(f"an RTDE message of size {size} (less than its header)")
            if len(self._buffer) < size:
                break
            out.append((kind, bytes(self._buffer[HEADER.size: size])))
            del self._buffer[:size]
        return out


def split_names(text):
    """The field names of a setup request: comma-separated; a trailing comma
    (ur_rtde ends every list with one) closes the list, it is not a name."""
    names = text.split(",")
    if names and names[-1] == "":
        names.pop()
    return names


class Recipe:
    """Field names with their types, and the struct that packs them after
    the ``uint8 recipe_id``."""

    def __init__(self, recipe_id, names, types):
        self.id = recipe_id
        self.names = list(names)
        self.types = list(types)
        self.struct = struct.Struct(">B" + "".join(TYPES[t] for t in self.types))
        self._sizes = [int(TYPES[t][:-1] or 1) for t in self.types]

    def pack(self, values):
        """A data package payload from one value per field (vectors as sequences)."""
        flat = []
        for value, size in zip(values, self._sizes):
            if size == 1:
                flat.append(value)
            else:
                flat.extend(value)
        return self.struct.pack(self.id, *flat)

    def unpack(self, payload):
        """{name: value} of a data package payload (its recipe id first)."""
        flat = self.struct.unpack(payload)[1:]
        out, i = {}, 0
        for name, size in zip(self.names, self._sizes):
            out[name] = flat[i] if size == 1 else flat[i: i + size]
            i += size
        return out


def parse_output_setup(payload):
    """(frequency, names) of an output setup request."""
    (frequency,) = unpack_from(">d", payload)
    return frequency, split_names(payload[8:].decode("utf-8", "replace"))
