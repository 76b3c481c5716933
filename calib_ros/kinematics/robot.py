# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Robot descriptions: YAML (Appendix A, POE, standard or modified DH) or a URDF serial chain.

YAML keys (SI units)::

    name: my_arm
    convention: appendix_a | poe | standard_dh | modified_dh
    joints:
      - {name: j1, type: revolute, limits: [lo, hi]}                                  # appendix_a
      - {name: j1, type: revolute, twist: [vx, vy, vz, wx, wy, wz], limits: [lo, hi]}  # poe
      - {name: j1, type: revolute, a: 0.0, alpha: -1.5708, d: 0.29, theta_offset: 0.0,
         limits: [lo, hi]}                                                            # DH
    parameters: {a: 0.230, b: 0.139, ..., z6: 0.435}   # appendix_a: the design values a..z6
    g_st0: 4x4 nested list          # poe: the measured point's frame at zero joints
    tool: [x, y, z]                 # DH: the measured point in the last link's frame

An ``appendix_a`` description is the roof bolter of the ELGA-RELM paper with the machine's own
joint names, limits and design values (``config/roof_bolter.yaml`` is the built-in one); it
becomes a :class:`~calib_ros.kinematics.roof_bolter.RoofBolterKinematics`, which every method
takes. The other conventions become a :class:`~calib_ros.kinematics.poe.SerialArm`. Both have
``name``, ``joint_names``, ``joint_types``, ``joint_limits`` and ``n_joints``: that is what a
*robot* is to the rest of calib_ros.

The file is parsed with ``yaml.safe_load`` and every key is checked: nothing in it is ever
executed. :func:`load_robot` also takes the built-in names of :data:`BUILT_IN`.
"""

from pathlib import Path
import xml.etree.ElementTree as ElementTree

from calib_ros.errors import ConfigError
from calib_ros.kinematics.poe import iiwa7_arm, joint_twist, SerialArm
from calib_ros.kinematics.roof_bolter import JOINT_TYPES, PARAMETER_NAMES, RoofBolterKinematics
from calib_ros.kinematics.transforms import rot_x, rot_z
import numpy as np
from scipy.spatial.transform import Rotation
import yaml

CONVENTIONS = ('appendix_a', 'poe', 'standard_dh', 'modified_dh')
JOINT_KINDS = ('revolute', 'prismatic')
#: The limits (rad) given to a URDF joint without any: continuous joints turn two turns
#: either way (a multi-turn wrist); declare limits in the URDF where the machine has others.
CONTINUOUS_RANGE = 4.0 * np.pi
#: Built-in robots by name: the roof bolter of Appendix A and the Adjoint paper's iiwa.
BUILT_IN = {'roof_bolter': RoofBolterKinematics, 'kuka_lbr_iiwa_7_r800': iiwa7_arm}


def load_robot(source, base_link=None, tip_link=None):
    """
    Return the robot of a built-in name, a YAML description or a URDF file.

    A URDF chain runs from ``base_link`` to ``tip_link`` (defaults: the root and the only
    leaf). Robots pass through unchanged, so a caller may hand over either.
    """
    if isinstance(source, (SerialArm, RoofBolterKinematics)):
        return source
    if str(source) in BUILT_IN:
        return BUILT_IN[str(source)]()
    path = Path(source)
    if not path.is_file():
        raise ConfigError(f'robot: {str(source)!r} is neither a built-in robot '
                          f'({", ".join(BUILT_IN)}) nor a file ({path.resolve()} not found)')
    if path.suffix.lower() == '.urdf':
        return urdf_to_arm(path, base_link, tip_link)
    try:
        document = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ConfigError(f'{path.resolve()}: cannot read the robot description: {err}') from err
    try:
        return robot_from_description(document)
    except ConfigError as err:
        raise ConfigError(f'{path.resolve()}: {err}') from err


def robot_of_parameters(robot='roof_bolter', robot_description='', base_link='',
                        tip_link=''):
    """
    Return the robot that a node's parameters name: URDF XML if given, else ``robot``.

    ``robot_description`` takes the URDF text as robot_state_publisher does (a launch file's
    ``Command(['xacro ', ...])``); it wins over ``robot`` when not empty. Empty link names
    mean the defaults of :func:`urdf_string_to_arm`.
    """
    if robot_description.strip():
        return urdf_string_to_arm(robot_description, base_link or None, tip_link or None)
    return load_robot(robot, base_link or None, tip_link or None)


def _number_list(value, length, where) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != (length,) or not np.all(np.isfinite(array)):
        raise ConfigError(f'{where}: expected a list of {length} finite numbers, got {value!r}')
    return array


def _number(value, where) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ConfigError(f'{where}: expected a finite number, got {value!r}')
    return float(value)


def _check_keys(mapping, allowed, required, where):
    if not isinstance(mapping, dict):
        raise ConfigError(f'{where}: expected a mapping, got {type(mapping).__name__}')
    unknown = sorted(set(mapping) - set(allowed))
    if unknown:
        raise ConfigError(f'{where}: unknown keys {unknown}; allowed: {sorted(allowed)}')
    missing = [key for key in required if key not in mapping]
    if missing:
        raise ConfigError(f'{where}: missing keys {missing}')


def robot_from_description(document):
    """Build the robot of a parsed YAML description; ConfigError names the bad key."""
    _check_keys(document, {'name', 'convention', 'joints', 'g_st0', 'tool', 'parameters'},
                ('name', 'convention', 'joints'), 'robot description')
    if document['convention'] == 'appendix_a':
        return _appendix_a(document)
    return arm_from_description(document)


def _joint_list(joints, geometry) -> tuple:
    """Return (names, kinds, limits, the geometry keys' values) of a description's joints."""
    if not isinstance(joints, list) or not joints:
        raise ConfigError('joints: expected a non-empty list')
    names, kinds, limits, rows = [], [], [], []
    for index, joint in enumerate(joints):
        where = f'joints[{index}]'
        _check_keys(joint, {'name', 'type', 'limits', *geometry},
                    ('name', 'type', 'limits', *geometry), where)
        if joint['type'] not in JOINT_KINDS:
            raise ConfigError(f'{where}.type: expected one of {JOINT_KINDS}, '
                              f'got {joint["type"]!r}')
        low, high = _number_list(joint['limits'], 2, f'{where}.limits')
        if not low < high:
            raise ConfigError(f'{where}.limits: expected [lower, upper] with lower < upper')
        names.append(str(joint['name']))
        kinds.append(joint['type'])
        limits.append((low, high))
        rows.append({key: joint[key] for key in geometry})
    if len(set(names)) != len(names):
        raise ConfigError(f'joints: names must be unique, got {names}')
    return names, kinds, limits, rows


def _appendix_a(document) -> RoofBolterKinematics:
    """Return the Appendix-A roof bolter with the description's names, limits and values."""
    for key in ('g_st0', 'tool'):
        if key in document:
            raise ConfigError(f'convention appendix_a takes parameters, not {key!r}')
    names, kinds, limits, _ = _joint_list(document['joints'], ())
    if tuple(kinds) != JOINT_TYPES:
        raise ConfigError(f'joints: the Appendix-A chain has {len(JOINT_TYPES)} joints of types '
                          f'{list(JOINT_TYPES)} in this order, got {kinds}')
    parameters = document.get('parameters')
    _check_keys(parameters, PARAMETER_NAMES, PARAMETER_NAMES, 'parameters')
    design = [_number(parameters[key], f'parameters.{key}') for key in PARAMETER_NAMES]
    return RoofBolterKinematics(design, np.array(limits), names, str(document['name']))


def arm_from_description(document) -> SerialArm:
    """Build the POE arm of a parsed POE or DH description; ConfigError names the bad key."""
    _check_keys(document, {'name', 'convention', 'joints', 'g_st0', 'tool'},
                ('name', 'convention', 'joints'), 'robot description')
    convention = document['convention']
    if convention not in CONVENTIONS or convention == 'appendix_a':
        raise ConfigError(f'convention: expected one of {CONVENTIONS}, got {convention!r}')
    geometry = ('twist',) if convention == 'poe' else ('a', 'alpha', 'd', 'theta_offset')
    names, kinds, limits, values = _joint_list(document['joints'], geometry)
    rows = []
    for index, joint in enumerate(values):
        where = f'joints[{index}]'
        if convention == 'poe':
            rows.append(_number_list(joint['twist'], 6, f'{where}.twist'))
        else:
            rows.append(np.array([_number(joint[key], f'{where}.{key}') for key in geometry]))
    used, unused = ('g_st0', 'tool') if convention == 'poe' else ('tool', 'g_st0')
    if unused in document or used not in document:
        raise ConfigError(f'convention {convention} takes {used!r}, not {unused!r}')
    if convention == 'poe':
        try:
            g_st0 = np.asarray(document['g_st0'], dtype=float)
        except (TypeError, ValueError):
            g_st0 = np.zeros(0)
        if g_st0.shape != (4, 4) or not np.all(np.isfinite(g_st0)):
            raise ConfigError('g_st0: expected a 4x4 matrix of finite numbers')
        twists = np.array(rows)
        for index, (kind, twist) in enumerate(zip(kinds, twists)):
            # A scale other than 1 is what a calibration finds, never a description's.
            if kind == 'prismatic' and abs(np.linalg.norm(twist[:3]) - 1.0) > 1e-9:
                raise ConfigError(f'joints[{index}].twist: a prismatic joint needs a unit '
                                  f'direction v, got |v| = {np.linalg.norm(twist[:3]):g}')
    else:
        tool = _number_list(document['tool'], 3, 'tool')
        twists, g_st0 = dh_to_poe(np.array(rows), kinds, tool,
                                  modified=convention == 'modified_dh')
    return SerialArm(str(document['name']), tuple(names), tuple(kinds), twists, g_st0,
                     np.array(limits))


def _rotation(matrix):
    out = np.eye(4)
    out[:3, :3] = matrix
    return out


def _translation(xyz):
    out = np.eye(4)
    out[:3, 3] = xyz
    return out


def dh_link(a, alpha, d, theta, modified=False) -> np.ndarray:
    """Return one DH link transform: standard Rz Tz Tx Rx, or Craig's modified Rx Tx Rz Tz."""
    if modified:
        return (_rotation(rot_x(alpha)) @ _translation([a, 0, 0]) @ _rotation(rot_z(theta))
                @ _translation([0, 0, d]))
    return (_rotation(rot_z(theta)) @ _translation([0, 0, d]) @ _translation([a, 0, 0])
            @ _rotation(rot_x(alpha)))


def dh_to_poe(table, kinds, tool, modified=False) -> tuple:
    """
    Return (twists (n, 6), g_st0) of a DH table (n, 4) of ``a, alpha, d, theta_offset``.

    Standard DH: joint i turns about (slides along) z of frame i - 1; modified DH: z of frame
    i. The twists are those axes at zero joint values, in the base frame.
    """
    frame = np.eye(4)
    twists = []
    for (a, alpha, d, offset), kind in zip(table, kinds):
        link = dh_link(a, alpha, d, offset, modified)
        axis_frame = frame @ link if modified else frame
        twists.append(joint_twist(kind, axis_frame[:3, 2], axis_frame[:3, 3]))
        frame = frame @ link
    return np.array(twists), frame @ _translation(tool)


def urdf_to_arm(path, base_link=None, tip_link=None, name=None) -> SerialArm:
    """Import the serial chain of a URDF file (see :func:`urdf_string_to_arm`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f'{path.resolve()}: cannot read the URDF: {err}') from err
    return urdf_string_to_arm(text, base_link, tip_link, name, str(path.resolve()))


def urdf_string_to_arm(text, base_link=None, tip_link=None, name=None,
                       source='robot_description') -> SerialArm:
    """
    Import the serial chain of URDF XML ``text`` from ``base_link`` to ``tip_link`` as a POE arm.

    Defaults: the root link and the one leaf (a tree with several leaves needs ``tip_link``).
    Fixed joints fold into the next joint; revolute, continuous and prismatic joints become
    twists from their origin and axis; ``g_st0`` is the tip link's frame at zero. ``name``
    defaults to the URDF's robot name; ``source`` names the text in messages (a file, or the
    ``robot_description`` parameter).
    """
    root = parse_urdf(text, source)
    chain = urdf_chain(root, base_link, tip_link, source)
    frame = np.eye(4)
    names, kinds, twists, limits = [], [], [], []
    for joint in chain:
        frame = frame @ joint_origin(joint)
        kind = joint.get('type')
        if kind == 'fixed':
            continue
        axis = frame[:3, :3] @ joint_axis(joint)
        limit = joint.find('limit')
        if kind == 'continuous' or limit is None:
            low, high = -CONTINUOUS_RANGE, CONTINUOUS_RANGE
        else:
            low, high = float(limit.get('lower', '0')), float(limit.get('upper', '0'))
        names.append(joint.get('name'))
        kinds.append('prismatic' if kind == 'prismatic' else 'revolute')
        limits.append((low, high))
        twists.append(joint_twist(kinds[-1], axis, frame[:3, 3]))
    return SerialArm(name or root.get('name') or Path(source).stem, tuple(names),
                     tuple(kinds), np.array(twists), frame, np.array(limits))


def parse_urdf(text, source='robot_description'):
    """Return the ``<robot>`` element of URDF XML ``text``; ConfigError if it is not one."""
    try:
        # Leading blank lines before the XML declaration are common in exported URDFs.
        root = ElementTree.fromstring(text.lstrip())
    except ElementTree.ParseError as err:
        raise ConfigError(f'{source}: cannot read the URDF: {err}') from err
    if root.tag != 'robot':
        raise ConfigError(f'{source}: not a URDF (root element <{root.tag}>)')
    return root


def joint_origin(joint) -> np.ndarray:
    """Return a URDF joint's origin (4, 4): its child's frame in its parent's at zero."""
    origin = joint.find('origin')
    xyz = [float(v) for v in (origin.get('xyz', '0 0 0') if origin is not None
                              else '0 0 0').split()]
    rpy = [float(v) for v in (origin.get('rpy', '0 0 0') if origin is not None
                              else '0 0 0').split()]
    local = np.eye(4)
    # URDF's roll-pitch-yaw about fixed axes: R = Rz(yaw) Ry(pitch) Rx(roll).
    local[:3, :3], local[:3, 3] = Rotation.from_euler('xyz', rpy).as_matrix(), xyz
    return local


def joint_axis(joint) -> np.ndarray:
    """Return a moving URDF joint's unit axis in its own frame (default x)."""
    source = joint.get('name')
    kind = joint.get('type')
    if kind not in ('revolute', 'continuous', 'prismatic'):
        raise ConfigError(f'joint {source!r} of type {kind!r} is not supported in a serial '
                          'chain')
    axis_element = joint.find('axis')
    axis = np.array([float(v) for v in (axis_element.get('xyz') if axis_element is not None
                                        else '1 0 0').split()])
    return axis / np.linalg.norm(axis)


def urdf_chain(root, base_link=None, tip_link=None, source='robot_description') -> list:
    """Return the joint elements from ``base_link`` down to ``tip_link``, in order."""
    by_child, children = {}, {}
    for joint in root.findall('joint'):
        parent, child = joint.find('parent'), joint.find('child')
        if parent is None or child is None:
            raise ConfigError(f'{source}: joint {joint.get("name")!r} lacks parent or child')
        by_child[child.get('link')] = joint
        children.setdefault(parent.get('link'), []).append(child.get('link'))
    links = [link.get('name') for link in root.findall('link')]
    roots = [link for link in links if link not in by_child]
    base_link = base_link or (roots[0] if len(roots) == 1 else None)
    leaves = [link for link in links if link not in children]
    tip_link = tip_link or (leaves[0] if len(leaves) == 1 else None)
    if base_link is None or tip_link is None:
        raise ConfigError(f'{source}: name base_link and tip_link (roots {roots}, leaves '
                          f'{leaves})')
    chain, link = [], tip_link
    while link != base_link:
        if link not in by_child:
            raise ConfigError(f'{source}: link {link!r} is not below {base_link!r}')
        chain.append(by_child[link])
        link = by_child[link].find('parent').get('link')
    for joint in chain:
        if joint.get('type') != 'fixed':
            try:
                joint_axis(joint)
            except ConfigError as err:
                raise ConfigError(f'{source}: {err}') from err
    return chain[::-1]


def description_of(robot) -> dict:
    """Return the YAML description of ``robot`` (what :func:`robot_from_description` reads)."""
    if isinstance(robot, RoofBolterKinematics):
        return {'name': robot.name, 'convention': 'appendix_a',
                'parameters': dict(zip(PARAMETER_NAMES, robot.design_parameters.tolist())),
                'joints': [{'name': name, 'type': kind, 'limits': limits.tolist()}
                           for name, kind, limits in zip(
                               robot.joint_names, robot.joint_types, robot.joint_limits)]}
    return {'name': robot.name, 'convention': 'poe',
            'joints': [{'name': name, 'type': kind, 'twist': twist.tolist(),
                        'limits': limits.tolist()}
                       for name, kind, twist, limits in zip(
                           robot.joint_names, robot.joint_types, robot.twists,
                           robot.joint_limits)],
            'g_st0': robot.g_st0.tolist()}
