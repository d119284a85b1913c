"""Model files shipped with the package and plant construction helpers.

:class:`RobotModel` says what to load from a model file of any fixed-base arm
that Drake parses (URDF, SDFormat, MJCF) and how: the driven joints, the
positions at which every other joint is held, the folders of its
``package://`` URIs, where an unattached root is welded to the world, the
rotor inertia. :func:`load_plant` builds the MultibodyPlant from it with
Drake's own API (the file itself is never rewritten): held joints become weld
joints at their positions (``RemoveJoint``, a ``WeldJoint`` of the same name
between the same frames), a driven joint without an actuator gets one, an
unattached root is welded to the world. What is refused (a driven floating
joint, a closed kinematic loop, a joint type the regressor does not support)
is refused before any simulation, with the joint named.
"""
import contextlib
import logging
import re
import math
import numbers
import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable, WeldJoint


def data_dir(name):
    """A folder of the project's data: ``dynmod_drake/data/NAME`` in an
    installed package (a wheel ships models/ and experiments/ there), the
    checkout's top-level ``NAME`` otherwise."""
    installed = Path(__file__).resolve().parent / "data" / name
    return installed if installed.is_dir() else Path(__file__).resolve().parent.parent / name


MODELS_DIR = data_dir("models")
ARM3_SDF = MODELS_DIR / "arm3.sdf"
UR10_URDF = MODELS_DIR / "ur10.urdf"
#: The project's models are the Drake package of this name (models/package.xml):
#: ``package://dynmod_drake/ur10.urdf`` is models/ur10.urdf.
PACKAGE_NAME = "dynmod_drake"

#: Joint types a driven joint may have (those of the regressor kernel, besides welds).
DRIVEN_TYPES = ("revolute", "prismatic")
#: Reflected rotor inertia assumed for a driven joint whose model file gives none
#: (docs/own_robot.md): ROTOR_COEFFICIENT sqrt(effort limit / 1 N m) kg m^2, a fit of the
#: reflected inertias Franka publishes for the FR3 arm (0.606 and 0.462 kg m^2 on its 87 N m
#: joints, 0.206 kg m^2 on its 12 N m joints; within 15 % of each), and ROTOR_NO_LIMIT
#: (the FR3's wrist value) for a joint without an effort limit.
ROTOR_COEFFICIENT = 0.058
ROTOR_NO_LIMIT = 0.206


def assumed_rotor_inertia(effort_limit):
    """The reflected rotor inertia (kg m^2) assumed for a joint of this
    effort limit (N m; inf: none) whose model file gives none."""
    if not math.isfinite(effort_limit) or effort_limit <= 0:
        return ROTOR_NO_LIMIT
    return ROTOR_COEFFICIENT * math.sqrt(effort_limit)


def _pairs(value, what):
    """A mapping (or pairs) as a sorted tuple of (str, value) pairs."""
    items = value.items() if hasattr(value, "items") else value
    try:
        return tuple(sorted((str(k), v) for k, v in items))
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a mapping, got {value!r}") from None


def _is_sequence(value):
    try:
        iter(value)
    except TypeError:
        return False
    return not hasattr(value, "items")


def _number(where, value, field):
    """``value`` as a float (a ModelError of ``field`` naming ``where`` if it is not a finite number)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) and not (
            isinstance(value, np.ndarray) and value.ndim == 0 and np.issubdtype(value.dtype, np.number)) \
            or not math.isfinite(value):
        raise ModelError(field, f"{where} must be a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class RobotModel:
    """What to load from a model file, and how (:func:`load_plant`).

    Parameters
    ----------
    file : the model file (URDF, SDFormat or MJCF): a path (absolute,
        relative to the working directory or to the project's models/
        folder; ``~`` and ``$VARIABLE`` expanded) or a ``package://NAME/...``
        URI.
    joints : the driven joints, base to tip (empty: every revolute and
        prismatic joint not in ``hold`` nor in a mimic pair, whose joints are
        held). Each is revolute or prismatic.
    hold : {joint: position} of joints that are not driven (rad or m);
        every other joint that is not driven is held at its default
        position. A held joint becomes a weld joint at that position.
    packages : {package name: folder (``~``, ``$VARIABLE`` expanded)} for ``package://`` URIs; the first
        package.xml found upwards from the file is added by itself, and so
        is this project's package (``package://dynmod_drake/...``).
    base_pose : [x, y, z, roll, pitch, yaw] (m, rad) at which a root body
        that the file does not attach to the world is welded to it (empty:
        the origin; refused for a file that attaches every root itself).
    rotor_inertia : the reflected rotor inertia of each driven joint (kg
        m^2; one value for all, or one per joint). Empty: the file's, and
        if the file gives none at all the value of
        :func:`assumed_rotor_inertia` for each driven joint.
    """
    file: str
    joints: tuple = ()
    hold: tuple = ()
    packages: tuple = ()
    base_pose: tuple = ()
    rotor_inertia: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "file", str(self.file))
        if isinstance(self.joints, str) or not _is_sequence(self.joints):
            raise ModelError("joints", f"joints must be a list of joint names, got {self.joints!r}")
        object.__setattr__(self, "joints", tuple(str(j) for j in self.joints))
        object.__setattr__(self, "hold", tuple((k, _number(f"hold.{k}", v, "hold")) for k, v in
                                               _pairs(self.hold, "hold")))
        object.__setattr__(self, "packages", tuple((k, str(v)) for k, v in _pairs(self.packages, "packages")))
        for name in ("base_pose", "rotor_inertia"):
            values = getattr(self, name)
            if isinstance(values, str) or not _is_sequence(values):
                raise ModelError(name, f"{name} must be a list of numbers, got {values!r}")
            object.__setattr__(self, name, tuple(_number(f"{name}[{i}]", v, name) for i, v in enumerate(values)))

    @classmethod
    def of(cls, model, held_joints=None):
        """A RobotModel from a RobotModel or a file name (``held_joints``:
        more held joints, {joint: position})."""
        if not isinstance(model, RobotModel):
            model = cls(file=model)
        if held_joints is not None and not isinstance(held_joints, Mapping):
            raise ModelError("held_joints", f"held_joints must be a mapping {{joint: position}}, got "
                                            f"{held_joints!r}"[:300])
        if held_joints:
            hold = dict(model.hold)
            hold.update(held_joints)
            model = cls(file=model.file, joints=model.joints, hold=hold, packages=model.packages,
                        base_pose=model.base_pose, rotor_inertia=model.rotor_inertia)
        return model

    @classmethod
    def from_config(cls, robot):
        """The RobotModel of a scenario's ``robot`` section (a RobotConfig)."""
        return cls(file=robot.model, joints=robot.joints, hold=robot.hold, packages=robot.packages,
                   base_pose=robot.base_pose, rotor_inertia=robot.rotor_inertia)

    @property
    def name(self):
        """The file's name, for messages."""
        return self.file


class ModelError(ValueError):
    """A model that cannot be loaded as asked; ``field`` names what was
    wrong (``model``, ``joints``, ``hold``, ``packages.NAME``,
    ``rotor_inertia``, ``base_pose``), for the scenario's message."""

    def __init__(self, field, message):
        super().__init__(message)
        self.field = field


def drake_failure(error):
    """What a Drake assertion says, without its source location: pydrake
    raises one as SystemExit("Failure at FILE:LINE in FUNCTION(): condition
    '...' failed."), which an ``except Exception`` does not catch; None for
    another SystemExit."""
    text = " ".join(str(error).split())
    match = re.match(r"Failure at \S+ in (.*)", text)
    return match.group(1) if match else None


class ModelWarning(UserWarning):
    """What loading a model file changed that the file did not say: an
    actuator added to a driven joint, a root body welded to the world."""


def resolve_model_path(path, packages=None):
    """Return an existing model path: absolute, relative to the working
    directory, or relative to the project's models/ folder (or its parent);
    or the file of a ``package://`` URI (``packages``: a PackageMap)."""
    text = os.path.expanduser(os.path.expandvars(str(path)))
    if text.startswith(("package://", "model://")):
        pm = packages if packages is not None else _package_map(())
        try:
            return Path(pm.ResolveUrl(text)).resolve()
        except RuntimeError as e:
            raise FileNotFoundError(f"model file not found: {text!r} ({' '.join(str(e).split())})") from None
    p = Path(text)
    for candidate in (p, Path.cwd() / p, MODELS_DIR / p, MODELS_DIR.parent / p):
        if os.path.isfile(candidate):        # (os.path: False for a name too long, no OSError)
            return candidate.resolve()
    unset = " (an environment variable in it is not set)" if "$" in text else ""
    raise FileNotFoundError(f"model file not found: {text!r}{unset} (looked in ., {MODELS_DIR})")


def model_path(model):
    """The file a RobotModel (or a model file name) loads, resolved (its
    ``package://`` URI through its packages)."""
    model = RobotModel.of(model)
    return resolve_model_path(model.file, _package_map(model.packages))


def _gives_rotor_inertia(path):
    """Whether a model file gives a rotor inertia anywhere: an element
    ``<drake:rotor_inertia>`` or an MJCF ``armature`` attribute (not a
    comment or a name that mentions them)."""
    import xml.etree.ElementTree as ET
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):         # e.g. a drake: prefix the file does not declare
        text = Path(path).read_text(errors="replace")
        return "<drake:rotor_inertia" in text or "armature=" in text
    return any(e.tag.rsplit("}", 1)[-1].rsplit(":", 1)[-1] == "rotor_inertia" or "armature" in e.attrib
               for e in root.iter())


def included_files(model):
    """The files an SDFormat model file ``<include>``s (``<uri>``: a path
    relative to the including file, or ``package://`` / ``model://``
    through the model's packages), resolved, recursively; those that
    cannot be resolved here are left out (Drake's parser says what it
    could not load)."""
    import xml.etree.ElementTree as ET
    model = RobotModel.of(model)
    pm, top = _package_map(model.packages), model_path(model)
    _add_enclosing_package(pm, top)                # the packages load_plant resolves the model's URIs with
    found, todo = [], [top]
    while todo:
        path = todo.pop()
        try:
            uris = [e.text.strip() for e in ET.parse(path).getroot().iter("uri")
                    if e.text and e.text.strip()] if path.suffix.lower() == ".sdf" else []
        except (OSError, ET.ParseError):
            continue
        for uri in uris:
            try:
                target = (resolve_model_path(uri, pm) if uri.startswith(("package://", "model://"))
                          else (path.parent / uri).resolve())
            except (FileNotFoundError, OSError):
                continue
            if target.is_dir():
                target = target / "model.sdf"
            if target.is_file() and target not in found and target != path:
                found.append(target)
                todo.append(target)
    return found


def _package_map(packages):
    """A PackageMap with the given {name: folder} pairs and this project's package."""
    pm = PackageMap.MakeEmpty()
    for name, folder in packages:
        folder = os.path.expanduser(os.path.expandvars(folder))
        if not Path(folder).is_dir():
            raise ModelError(f"packages.{name}", f"packages.{name}: no folder {folder!r}")
        pm.Add(name, str(Path(folder).resolve()))
    if not pm.Contains(PACKAGE_NAME):
        pm.Add(PACKAGE_NAME, str(MODELS_DIR))
    return pm


def _add_enclosing_package(pm, path):
    """Add the package of the first package.xml found upwards from ``path``
    (unless a package of that name is known already), by the name in its
    package.xml and by the name of its folder (files often name their
    package after the folder: example-robot-data's package.xml says
    example_robot_descriptions, its URDFs package://example-robot-data/...)."""
    for folder in path.parents:
        manifest = folder / "package.xml"
        if manifest.is_file():
            found = PackageMap.MakeEmpty()
            try:
                found.AddPackageXml(str(manifest))
            except RuntimeError as e:
                raise ModelError("model", f"{manifest}: not a readable package.xml "
                                          f"({' '.join(str(e).split())})") from None
            for name in found.GetPackageNames():
                if not pm.Contains(name):
                    pm.Add(name, found.GetPath(name))
            if not pm.Contains(folder.name):
                pm.Add(folder.name, str(folder))
            return


def model_packages(model):
    """{package name: folder} that :func:`load_plant` resolves the model's
    ``package://`` URIs with (the given ones, the enclosing package, this project's)."""
    model = RobotModel.of(model)
    pm = _package_map(model.packages)
    _add_enclosing_package(pm, resolve_model_path(model.file, pm))
    return {name: pm.GetPath(name) for name in sorted(pm.GetPackageNames())}


def _urdf_facts(path):
    """From a URDF file (read, never rewritten): {joint: effort limit} of its
    <limit effort> and the (joint, joint it mimics) pairs. Empty for other formats."""
    if path.suffix.lower() != ".urdf":
        return {}, []
    import xml.etree.ElementTree as ET
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError:
        return {}, []
    efforts, mimics = {}, []
    for joint in root.iter("joint"):
        limit, mimic = joint.find("limit"), joint.find("mimic")
        if limit is not None and limit.get("effort") is not None:
            try:
                efforts[joint.get("name")] = float(limit.get("effort"))
            except ValueError:
                pass
        if mimic is not None:
            mimics.append((joint.get("name"), mimic.get("joint")))
    return efforts, mimics


def _mjcf_free_bodies(path, text=None):
    """{body: its pos} of the bodies of an MJCF file (``text``: its content) on a free joint
    (``<freejoint/>``, ``<joint type="free">``), which Drake leaves free (no joint, the pos not kept)."""
    if path.suffix.lower() != ".xml":
        return {}
    import xml.etree.ElementTree as ET
    try:
        root = ET.fromstring(text) if text is not None else ET.parse(path).getroot()
    except ET.ParseError:
        return {}
    return {body.get("name"): body.get("pos", "0 0 0") for body in root.iter("body")
            if body.find("freejoint") is not None
            or any(j.get("type") == "free" for j in body.findall("joint"))}


def _bad_urdf_limit(path):
    """The first URDF joint whose <limit> Drake refuses (lower above upper, a
    negative velocity), as text naming it; None if none is found."""
    import xml.etree.ElementTree as ET
    try:
        joints = ET.parse(path).getroot().iter("joint") if path.suffix.lower() == ".urdf" else []
        for joint in joints:
            limit = joint.find("limit")
            if limit is None:
                continue
            lower, upper = float(limit.get("lower", 0)), float(limit.get("upper", 0))
            if lower > upper or float(limit.get("velocity", 0)) < 0:
                shown = " ".join(f'{k}="{limit.get(k)}"' for k in ("lower", "upper", "velocity") if limit.get(k))
                return f"joint '{joint.get('name')}' has <limit {shown}>"
    except (ET.ParseError, ValueError, OSError):
        pass
    return None


def _joints(plant):
    return [plant.get_joint(i) for i in plant.GetJointIndices()]


def _closed_loop_joint(plant):
    """The first joint that closes a kinematic loop (its two bodies are
    already connected by the joints before it), or None."""
    root = {}

    def find(b):
        while root.setdefault(b, b) != b:
            b = root[b]
        return b
    for joint in _joints(plant):
        a, b = find(int(joint.parent_body().index())), find(int(joint.child_body().index()))
        if a == b:
            return joint
        root[b] = a
    return None


def _held_pose(joint, position):
    """X_FM of a one-dof joint at ``position`` (revolute: a rotation about
    its axis; prismatic: a translation along it)."""
    if joint.type_name() == "revolute":
        return RigidTransform(RotationMatrix(AngleAxis(position, joint.revolute_axis())))
    return RigidTransform(position * np.asarray(joint.translation_axis()))


def _hold(plant, joint, position):
    """Replace ``joint`` by a weld joint of the same name between the same
    frames at ``position``; returns the weld."""
    if joint.type_name() in DRIVEN_TYPES:
        X_FM = _held_pose(joint, position)
    else:
        try:
            X_FM = joint.GetDefaultPose()
        except RuntimeError:
            raise ModelError("joints", f"joint {joint.name()!r} is a {joint.type_name()} joint: it can neither be "
                                       "driven nor held (a held joint is revolute or prismatic)") from None
    for index in plant.GetJointActuatorIndices():
        if plant.get_joint_actuator(index).joint().index() == joint.index():
            plant.RemoveJointActuator(plant.get_joint_actuator(index))
    name, F, M = joint.name(), joint.frame_on_parent(), joint.frame_on_child()
    plant.RemoveJoint(joint)
    return plant.AddJoint(WeldJoint(name=name, frame_on_parent_F=F, frame_on_child_M=M, X_FM=X_FM))


def _check_held_position(file, joint, position, by="robot.hold holds"):
    """A ModelWarning if ``joint`` (revolute or prismatic) is held outside
    the position limits of the file (a q0 outside them is flagged by the
    run; a held joint is not in the run's state)."""
    if joint.type_name() not in DRIVEN_TYPES:
        return
    low, high = float(joint.position_lower_limits()[0]), float(joint.position_upper_limits()[0])
    if not low <= position <= high:
        unit = "rad" if joint.type_name() == "revolute" else "m"
        warnings.warn(f"{file}: {by} joint {joint.name()!r} at {position:g} {unit}, outside its "
                      f"limits [{low:g}, {high:g}] {unit} in the file", ModelWarning, stacklevel=3)


#: an XML comment (removed first: one could mention a ``<collision`` tag)
_COMMENT = re.compile(r"<!--.*?-->", re.S)
#: a URDF or SDFormat element that gives a body collision geometry (they do not nest)
_COLLISION = re.compile(r"<collision\b[^>]*?/>|<collision\b.*?</collision\s*>", re.S)
#: a reference to another file in a URDF (``filename="..."``) and in an SDFormat file (``<uri>...</uri>``)
_URDF_FILE = re.compile(r"""(\bfilename\s*=\s*)(["'])(.*?)\2""", re.S)
_SDF_URI = re.compile(r"(<uri>\s*)([^<]*?)(\s*</uri>)")


def without_collisions(path):
    """The text of a URDF or SDFormat file without its collision geometry, its
    file references by path made ``file://`` URIs (the text is parsed from a
    string), or None for another format. For a view of the robot: Drake's
    SceneGraph makes a convex hull of every collision mesh it registers, and
    cannot for some formats (STL) that a visual mesh may have."""
    path = Path(path)
    if path.suffix.lower() not in (".urdf", ".sdf"):
        return None

    def uri(value):         # a path (relative to the file): Drake takes only file:// URIs in a string
        return (path.parent / value).resolve().as_uri() if value and "://" not in value else value
    text = _COLLISION.sub("", _COMMENT.sub("", path.read_text(errors="replace")))
    text = _URDF_FILE.sub(lambda m: m[1] + m[2] + uri(m[3]) + m[2], text)
    return _SDF_URI.sub(lambda m: m[1] + uri(m[2]) + m[3], text)


@contextlib.contextmanager
def drake_log_collected():
    """Drake's log records of level WARNING and above meanwhile, in the list
    this yields, instead of on stderr (the records below are dropped)."""
    drake_log, noted = logging.getLogger("drake"), []
    saved = drake_log.level, drake_log.propagate, list(drake_log.handlers)
    collect = logging.Handler(logging.WARNING)
    collect.emit = noted.append
    drake_log.handlers, drake_log.propagate = [collect], False
    drake_log.setLevel(logging.WARNING)
    # pydrake configures the root logger (logging.basicConfig) at its first message if the root has
    # no handler: every INFO record of another library (Dask's) would then be printed
    quiet_root = logging.NullHandler() if not logging.root.handlers else None
    if quiet_root is not None:
        logging.root.addHandler(quiet_root)
    try:
        yield noted
    finally:
        drake_log.setLevel(saved[0])
        drake_log.propagate, drake_log.handlers = saved[1], saved[2]
        if quiet_root is not None:
            logging.root.removeHandler(quiet_root)


def add_model(plant, model, *, held_joints=None, visual_only=False):
    """Parse a model (a :class:`RobotModel` or a file name; ``held_joints``:
    more held joints) into a plant that is not finalized yet, and make it the
    fixed-base arm the model says. ``visual_only``: without the file's
    collision geometry (:func:`without_collisions`; a view of the robot, its
    dynamics the same). Returns a dict of what was done beyond
    the file: ``added_actuators`` (``zero_effort``: those of them whose
    file gives an effort limit of 0, added without one), ``welded_roots``, ``held`` ({joint:
    position}), ``driven`` (names), ``rotor_inertia`` ({joint: [kg m^2,
    "file" | "given" | "assumed"]}), ``mimic`` (the names of the joints in a
    URDF ``<mimic>`` pair, all held). The visual geometry of the file is
    registered only if the plant has a SceneGraph (the replays); it never
    enters the dynamics."""
    model = RobotModel.of(model, held_joints)
    pm = _package_map(model.packages)
    try:
        path = resolve_model_path(model.file, pm)
    except FileNotFoundError as e:
        raise ModelError("model", str(e)) from None
    _add_enclosing_package(pm, path)
    parser = Parser(plant)
    parser.package_map().AddMap(pm)
    # the parser's notes on tags it ignores (safety_controller, ...) are kept quiet; what it says of
    # an inertia it found physically invalid (and replaced by its own) is a ModelWarning
    text = without_collisions(path) if visual_only else None
    try:
        with drake_log_collected() as noted:
            if text is None:
                parser.AddModels(str(path))
            else:
                parser.AddModelsFromString(text, path.suffix.lower()[1:])
    except (RuntimeError, ValueError) as e:      # (a malformed attribute's value arrives as a ValueError)
        raise ModelError("model", f"Drake cannot parse {model.file}: {' '.join(str(e).split())[:400]}") from None
    except SystemExit as e:
        failure = drake_failure(e)
        if failure is None:
            raise
        hint = ""
        if "limits" in failure:
            hint = f" ({_bad_urdf_limit(path) or 'check the joints'}: a <limit> needs lower <= upper and velocity >= 0)"
        raise ModelError("model", f"Drake cannot load {model.file}: {failure[:400]}{hint}") from None
    floating = set()       # bodies on a URDF <joint type="floating">, which Drake leaves free (no joint, no pose)
    for record in noted:
        note = re.sub(r"Failure at \S+ in ", "", " ".join(record.getMessage().split()).split("warning: ", 1)[-1])
        floating.update(re.findall(r"type floating .*Leaving '([^']+)' as a free body", note))
        if "inertia" in note.lower():
            warnings.warn(f"{model.file}: Drake found an inertia physically invalid and uses its own in its "
                          f"place (check the file's <inertial>): {note[:400]}", ModelWarning, stacklevel=2)
    efforts, mimics = _urdf_facts(path)
    free_pos = _mjcf_free_bodies(path, text)
    floating |= set(free_pos)
    joints = {j.name(): j for j in _joints(plant)}
    movable = [j.name() for j in _joints(plant) if j.type_name() != "weld"]
    every = [j.name() for j in _joints(plant)]
    twice = sorted({name for name in movable if every.count(name) > 1})
    if twice:        # (joint names are unique within a model instance only: a <world> of two models)
        instances = sorted({plant.GetModelInstanceName(j.model_instance()) for j in _joints(plant)
                            if j.name() == twice[0]})
        raise ModelError("model", f"the joint name {twice[0]!r} is in more than one model of {model.file} "
                                  f"({', '.join(instances)}): joints are named by their name here (robot.joints, "
                                  "robot.hold, the logs), so give each joint a name of its own")

    def named(where, field, names):
        children = {j.child_body().name() for j in _joints(plant)}
        for name in names:
            if name not in joints:
                free = plant.HasBodyNamed(name) and name not in children
                raise ModelError(field, f"cannot {where} {name!r}: " + (
                    "it is a free body (Drake would give it a floating joint), not a joint a robot drives; "
                    "it is welded to the world at robot.base_pose" if free else
                    f"no joint of that name in the model (joints: {', '.join(movable) or 'none'})"))
    named("drive", "joints", model.joints)
    named("hold", "hold", dict(model.hold))
    hold = dict(model.hold)
    both = sorted(set(hold) & set(model.joints))
    if both:
        raise ModelError("hold", f"cannot hold {both[0]!r}: it is also a driven joint")
    if len(set(model.joints)) != len(model.joints):
        raise ModelError("joints", f"a joint is named twice: {list(model.joints)}")
    # the default: every revolute and prismatic joint, but those held and both joints of each mimic
    # pair (a coupler constraint: a driven joint cannot be constrained), which are held
    in_pairs = {name for pair in mimics for name in pair}
    driven = list(model.joints) or [name for name in movable if name not in hold and name not in in_pairs
                                    and joints[name].type_name() in DRIVEN_TYPES]
    held_pairs = [] if model.joints else sorted(name for name in in_pairs if name in joints and name not in hold)
    if held_pairs:
        warnings.warn(f"{model.file}: the joints of its mimic pairs {held_pairs} are held at their default "
                      "positions (robot.joints not given: a driven joint cannot be in a mimic pair)",
                      ModelWarning, stacklevel=2)
    for name in driven:
        kind = joints[name].type_name()
        if kind not in DRIVEN_TYPES:
            what = "a floating joint (a free body)" if "floating" in kind else f"a {kind} joint"
            raise ModelError("joints", f"cannot drive {name!r}: it is {what}; a driven joint is revolute or "
                                       "prismatic (the regressor's joint types)")
    loop = _closed_loop_joint(plant)
    if loop is not None:
        raise ModelError("model", f"joint {loop.name()!r} closes a kinematic loop: a closed chain is not "
                                  "supported (the regressor needs a tree of joints)")
    if plant.num_constraints():
        coupled = [pair for pair in mimics if pair[0] in driven or pair[1] in driven]
        if coupled or len(mimics) != plant.num_constraints():
            joint = coupled[0][0] if coupled else None
            raise ModelError(
                "joints" if joint else "model",
                (f"joint {joint!r} mimics {coupled[0][1]!r} (a coupler constraint) and one of them is driven"
                 if joint else f"the model has {plant.num_constraints()} constraints (closed kinematic loops)")
                + ": a constrained joint cannot be driven; hold both joints of a mimic pair")
        for constraint in plant.GetConstraintIds():
            plant.RemoveConstraint(constraint)
    held = {}
    for name in movable:
        if name not in driven:
            position = hold.get(name, float(joints[name].default_positions()[0])
                                if joints[name].num_positions() == 1 else 0.0)
            if name in hold:
                _check_held_position(model.file, joints[name], position)
            elif name in held_pairs:
                _check_held_position(model.file, joints[name], position, by="the default (a mimic pair) holds")
            _hold(plant, joints[name], position)
            held[name] = position
    joints = {j.name(): j for j in _joints(plant)}
    children = {int(j.child_body().index()) for j in _joints(plant)}      # (two models' welds may share a name)
    roots = [plant.get_body(i) for i in _body_indices(plant)
             if int(i) != int(plant.world_body().index()) and int(i) not in children]
    if model.base_pose and len(model.base_pose) != 6:
        raise ModelError("base_pose", f"base_pose must be [x, y, z, roll, pitch, yaw], got {list(model.base_pose)}")
    X_WB = (RigidTransform(RollPitchYaw(model.base_pose[3:]), model.base_pose[:3]) if model.base_pose
            else RigidTransform())
    if model.base_pose and not roots:
        raise ModelError("base_pose", f"{model.file} attaches every root body to the world itself: base_pose "
                                      f"{list(model.base_pose)} would place none (leave it out)")
    for body in roots:
        plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WB)
    if roots:
        on_floating = [b.name() for b in roots if b.name() in floating]
        pose = (f"pos {', '.join(free_pos[b] for b in on_floating if b in free_pos)}" if free_pos
                else "<origin>")         # (MJCF: the body's pos; URDF: the floating joint's origin)
        warnings.warn(f"{model.file}: the root {'bodies' if len(roots) > 1 else 'body'} "
                      f"{', '.join(repr(b.name()) for b in roots)} not attached to the world: welded to it at "
                      f"robot.base_pose {list(model.base_pose) or 'origin'}"
                      + (f" (the file's floating joint of {', '.join(map(repr, on_floating))} is no joint in Drake, "
                         f"and its {pose} is not kept: robot.base_pose places the robot)" if on_floating else ""),
                      ModelWarning, stacklevel=2)
    actuated = {plant.get_joint_actuator(i).joint().name(): plant.get_joint_actuator(i)
                for i in plant.GetJointActuatorIndices()}
    added = [name for name in driven if name not in actuated]
    # <limit effort="0"> (Drake adds no actuator for it): often a placeholder, taken as no limit here; a
    # drive that applies the model's limits refuses it (the scenario's checks: robot.limits)
    zero_effort = [name for name in added if not efforts.get(name, math.inf) > 0]
    for name in added:
        effort = efforts.get(name, math.inf)
        actuated[name] = plant.AddJointActuator(f"{name}_actuator", joints[name], effort if effort > 0 else math.inf)
    if added:
        warnings.warn(f"{model.file}: joints {added} have no actuator in the file: each got one (effort limit "
                      f"from the file's <limit effort>, or none"
                      + (f"; the effort limit 0 of {zero_effort}, a placeholder, taken as none)" if zero_effort
                         else ")"), ModelWarning, stacklevel=2)
    if model.rotor_inertia and len(model.rotor_inertia) not in (1, len(driven)):
        raise ModelError("rotor_inertia", f"rotor_inertia must have 1 or {len(driven)} entries (one per driven "
                                          f"joint), got {len(model.rotor_inertia)}")
    if any(not (math.isfinite(v) and v >= 0) for v in model.rotor_inertia):
        raise ModelError("rotor_inertia", f"rotor_inertia must be finite numbers >= 0, got {list(model.rotor_inertia)}")
    rotor = {}
    # a file that gives rotor inertia anywhere (<drake:rotor_inertia>, MJCF armature) is taken as it is
    gives_rotors = _gives_rotor_inertia(path)
    for k, name in enumerate(driven):
        actuator = actuated[name]
        ratio = actuator.default_gear_ratio()
        if model.rotor_inertia:
            value, source = model.rotor_inertia[k if len(model.rotor_inertia) > 1 else 0], "given"
        elif gives_rotors or actuator.default_rotor_inertia() > 0:
            value, source = actuator.default_reflected_inertia(), "file"
        else:
            value, source = assumed_rotor_inertia(actuator.effort_limit()), "assumed"
        if source != "file":
            actuator.set_default_rotor_inertia(value / ratio ** 2)
        rotor[name] = [value, source]
    return dict(added_actuators=added, zero_effort=zero_effort, welded_roots=[b.name() for b in roots], held=held,
                driven=driven, rotor_inertia=rotor, mimic=sorted({name for pair in mimics for name in pair}))


def _body_indices(plant):
    return [BodyIndex(i) for i in range(plant.num_bodies())]


def load_plant(model_file, *, time_step=0.0, builder=None, held_joints=None):
    """Parse a model (a :class:`RobotModel`, or a model file with every
    revolute and prismatic joint driven but mimic pairs) into a MultibodyPlant (continuous
    by default), make it the fixed-base arm the model says
    (:func:`add_model`), finalize it and return it. If ``builder`` is given,
    the plant is added to it (without a SceneGraph).

    ``held_joints`` ({joint name: position}) holds joints (as
    ``RobotModel(hold=...)``): a reduced model, as when the paper holds the
    UR10's joints 4-6 (Sec. VI)."""
    return load_model(model_file, time_step=time_step, builder=builder, held_joints=held_joints)[0]


def load_model(model_file, *, time_step=0.0, builder=None, held_joints=None):
    """As :func:`load_plant`; returns (plant, what :func:`add_model` returned)."""
    model = RobotModel.of(model_file, held_joints)
    if isinstance(time_step, bool) or not isinstance(time_step, numbers.Real) or not 0 <= time_step < math.inf:
        raise ValueError(f"time_step must be a finite number of seconds >= 0 (0: continuous), got {time_step!r}")
    plant = MultibodyPlant(time_step)
    if builder is not None:
        builder.AddSystem(plant)
    info = add_model(plant, model)
    plant.Finalize()
    order = joint_names(plant)
    if model.joints and order != list(model.joints):
        raise ModelError("joints", f"joints must be listed in the model's order (base to tip): {order}")
    # a kinematics-only file (no <inertial>): its joints move no mass, their dynamics the rotors' alone
    massless = [name for name in info["driven"]
                if not sum(plant.get_body(b).default_mass()
                           for b in plant.GetBodiesKinematicallyAffectedBy([plant.GetJointByName(name).index()])) > 0]
    if massless:
        warnings.warn(f"{model.file}: the joint{'s' if len(massless) > 1 else ''} {', '.join(massless)} move"
                      f"{'' if len(massless) > 1 else 's'} no mass (the links past {'them' if len(massless) > 1 else 'it'} "
                      "have no <inertial> or a mass of 0): the dynamics there are the rotor inertia alone",
                      ModelWarning, stacklevel=2)
    return plant, info


def joint_names(plant):
    """The names of the plant's one-dof joints in the order of q."""
    joints = [plant.get_joint(i) for i in plant.GetJointIndices()]
    return [j.name() for j in sorted((j for j in joints if j.num_positions() == 1), key=lambda j: j.position_start())]


def frame_names(plant):
    """The names of the plant's frames (any can be a task frame), sorted, without the world."""
    from pydrake.multibody.tree import ModelInstanceIndex
    names = {plant.get_frame(i).name() for m in range(plant.num_model_instances())
             for i in plant.GetFrameIndices(ModelInstanceIndex(m))}
    return sorted(names - {"", "world"})


def velocity_units(plant):
    """The unit each generalized velocity's coordinate is reported in: "deg"
    for a revolute joint, "m" for a prismatic one (one-dof joints only)."""
    units = [None] * plant.num_velocities()
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_velocities() == 1:
            units[joint.velocity_start()] = "m" if joint.type_name() == "prismatic" else "deg"
    if None in units:
        raise ValueError("velocity_units: every generalized velocity must belong to a one-dof joint")
    return units


class PlantKinematics:
    """Known kinematics: position and translational Jacobian of ``frame_name``
    of a MultibodyPlant (the "known kinematics" case, paper Sec. VI).

    The plant context the computations write q into is the caller's:
    ``scratch`` from :meth:`new_scratch`, kept by a system in a cache entry
    of its Context (one per Context); without it a new one is made per call."""

    def __init__(self, plant, frame_name):
        self._plant = plant
        if not plant.HasFrameNamed(frame_name):
            raise ValueError(f"the model has no frame named {frame_name!r}")
        self._frame = plant.GetFrameByName(frame_name)
        self._world = plant.world_frame()
        self._origin = np.zeros(3)

    def new_scratch(self):
        """A plant context to compute in."""
        return self._plant.CreateDefaultContext()

    def _at(self, q, scratch):
        context = scratch if scratch is not None else self._plant.CreateDefaultContext()
        self._plant.SetPositions(context, q)
        return context

    def position(self, q, scratch=None):
        return self._frame.CalcPoseInWorld(self._at(q, scratch)).translation().copy()

    def jacobian(self, q, scratch=None):
        return self._plant.CalcJacobianTranslationalVelocity(
            self._at(q, scratch), JacobianWrtVariable.kV, self._frame, self._origin,
            self._world, self._world)


def scaled_model(model_file, mass_scale=1.0, length_scale=1.0, folder=None):
    """A copy of ``model_file`` with every mass and inertia entry times
    ``mass_scale`` (SDFormat ``<mass>``, ``<ixx>`` ...; URDF ``<mass value>``,
    ``<inertia ixx= ...>``) and every translation of a pose times
    ``length_scale`` (SDFormat ``<pose>`` x y z, URDF ``<origin xyz>``: link
    lengths, centres of mass, the task frame; visual geometry sizes are
    kept), written to ``folder`` (default: the folder ``dynmod_models`` of
    the system's temporary directory: a derived input, not a result) under a
    name that says the scales and ends in a digest of its content, so that
    processes never overwrite each other's copy of another file of the same
    name; returns its path. For a controller whose model differs from the plant."""
    import hashlib
    import re
    import tempfile
    for name, x in (("mass", mass_scale), ("length", length_scale)):
        if not (math.isfinite(x) and x > 0):
            raise ValueError(f"a model's {name} scale must be positive, got {x!r}")
    path = resolve_model_path(model_file)
    text = path.read_text()
    num = r"[-+0-9.eE]+"
    mass = lambda m: f"{m.group(1)}{float(m.group(2)) * mass_scale!r}{m.group(3)}"
    text = re.sub(rf"(<(?:mass|ixx|iyy|izz|ixy|ixz|iyz)>\s*)({num})(\s*</)", mass, text)
    text = re.sub(rf"(<mass\s+value=\")({num})(\")", mass, text)
    text = re.sub(rf"(\b(?:ixx|iyy|izz|ixy|ixz|iyz)=\")({num})(\")", mass, text)

    def xyz(values):
        v = values.split()
        return " ".join([repr(float(a) * length_scale) for a in v[:3]] + v[3:])
    text = re.sub(r"(<pose[^>]*>)([^<]*)(</pose>)", lambda m: m.group(1) + xyz(m.group(2)) + m.group(3), text)
    text = re.sub(r"(<origin[^>]*\bxyz=\")([^\"]*)(\")", lambda m: m.group(1) + xyz(m.group(2)) + m.group(3), text)
    folder = Path(folder or Path(tempfile.gettempdir()) / "dynmod_models")
    folder.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    out = folder / f"{path.stem}_mass_x{mass_scale:g}_length_x{length_scale:g}_{digest}{path.suffix}"
    if not out.is_file() or out.read_text() != text:
        tmp = out.with_suffix(out.suffix + f".{os.getpid()}")
        tmp.write_text(text)
        os.replace(tmp, out)             # atomic: workers may write the same file at once
    return out
