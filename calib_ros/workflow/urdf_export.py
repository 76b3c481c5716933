# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
A calibrated URDF: the identified geometry written back into the joint origins.

The identified arm is in POE form: each moving joint's twist (its axis line) and the tool
frame. For each moving joint of the chain, its frame is moved as little as possible onto the
identified line (the axis turned by the smallest rotation, the origin projected onto it), and
its ``<origin>`` becomes that frame in its parent link's new frame; fixed joints keep theirs.
Joint zero offsets end up in the following origins, since a URDF has no offset. The URDF's
forward kinematics are then the identified arm's exactly. Two links are added: the measured
target (``calibration_target``, fixed to the tip link) and the measurement frame
(``calibration_tracker``, fixed to the base link), so that ``tf`` gives the target in the
tracker's frame as the model predicts it.
"""

from xml.etree import ElementTree

from calib_ros.errors import ConfigError
from calib_ros.kinematics.robot import (
    joint_axis, joint_origin, parse_urdf, urdf_chain, urdf_string_to_arm)
from calib_ros.methods.contract import HasResidualStage, IdentifiesSerialArm, resolved
import numpy as np
from scipy.spatial.transform import Rotation

TARGET_LINK = 'calibration_target'
TRACKER_LINK = 'calibration_tracker'
#: How close the URDF's chain must be to the model's nominal arm (m, and rad in the twists).
MATCH_TOLERANCE = 1e-6


def calibrated_geometry(model) -> tuple:
    """Return (identified SerialArm with the target, base RigidTransform) of a fitted model."""
    chosen = resolved(model)   # auto: the method it chose
    if not isinstance(chosen, IdentifiesSerialArm):
        raise ConfigError(f'export-urdf needs a model of a serial arm (rigid, lm, lm-relm or '
                          f'adjoint-*), not {chosen.method} of the roof bolter (Appendix A has '
                          'no URDF joint origins)')
    return chosen.identified_arm_, chosen.base_


def _smallest_rotation(source, target) -> np.ndarray:
    """Return the smallest rotation (3, 3) that turns unit vector ``source`` onto ``target``."""
    axis = np.cross(source, target)
    sine, cosine = np.linalg.norm(axis), float(np.dot(source, target))
    if sine < 1e-15:
        if cosine > 0:
            return np.eye(3)
        raise ConfigError("an identified joint axis is reversed from the URDF's")
    return Rotation.from_rotvec(axis / sine * np.arctan2(sine, cosine)).as_matrix()


def _set_origin(joint, transform):
    origin = joint.find('origin')
    if origin is None:
        origin = ElementTree.SubElement(joint, 'origin')
    origin.set('xyz', ' '.join(f'{value:.17g}' for value in transform[:3, 3]))
    rpy = Rotation.from_matrix(transform[:3, :3]).as_euler('xyz')
    origin.set('rpy', ' '.join(f'{value:.17g}' for value in rpy))


def _fixed_link(root, name, parent, transform):
    ElementTree.SubElement(root, 'link', name=name)
    joint = ElementTree.SubElement(root, 'joint', name=f'{name}_joint', type='fixed')
    ElementTree.SubElement(joint, 'parent', link=parent)
    ElementTree.SubElement(joint, 'child', link=name)
    _set_origin(joint, transform)


def export_urdf(text, model, base_link=None, tip_link=None, source='URDF') -> tuple:
    """
    Return (calibrated URDF text, notes) for ``model`` and the URDF ``text`` of its robot.

    ConfigError if the chain from ``base_link`` to ``tip_link`` is not the model's nominal
    arm, or the model has no serial-arm geometry. The notes say what a URDF cannot hold.
    """
    identified, base = calibrated_geometry(model)
    nominal = urdf_string_to_arm(text, base_link, tip_link, source=source)
    robot = model.kinematics
    if (nominal.joint_names != robot.joint_names
            or not np.allclose(nominal.twists, robot.twists, atol=MATCH_TOLERANCE)
            or not np.allclose(nominal.g_st0, robot.g_st0, atol=MATCH_TOLERANCE)):
        raise ConfigError(f'{source}: its chain {list(nominal.joint_names)} is not the '
                          f'nominal arm of the model ({robot.name}, joints '
                          f'{list(robot.joint_names)}): twists or tip frame differ')
    root = parse_urdf(text, source)
    chain = urdf_chain(root, base_link, tip_link, source)
    links = {link.get('name') for link in root.findall('link')}
    clash = {TARGET_LINK, TRACKER_LINK} & links
    if clash:
        raise ConfigError(f'{source}: already has {sorted(clash)}: it was exported before; '
                          'export from the original URDF')
    nominal_frame, new_frame, moving = np.eye(4), np.eye(4), 0
    for joint in chain:
        nominal_frame = nominal_frame @ joint_origin(joint)
        if joint.get('type') == 'fixed':
            new_frame = new_frame @ joint_origin(joint)
            continue
        v, w = identified.twists[moving, :3], identified.twists[moving, 3:]
        frame = np.eye(4)
        axis = nominal_frame[:3, :3] @ joint_axis(joint)
        if joint.get('type') == 'prismatic':
            # Its length is the reading's scale (the notes): the URDF's axis is a direction.
            frame[:3, :3] = _smallest_rotation(axis, v / np.linalg.norm(v)) @ \
                nominal_frame[:3, :3]
            frame[:3, 3] = nominal_frame[:3, 3]
        else:
            frame[:3, :3] = _smallest_rotation(axis, w) @ nominal_frame[:3, :3]
            # The point of the identified line nearest the nominal joint origin.
            on_line = np.cross(w, v)
            frame[:3, 3] = on_line + np.dot(nominal_frame[:3, 3] - on_line, w) * w
        _set_origin(joint, np.linalg.inv(new_frame) @ frame)
        new_frame, moving = frame, moving + 1
    tip = chain[-1].find('child').get('link')
    base_name = chain[0].find('parent').get('link')
    _fixed_link(root, TARGET_LINK, tip, np.linalg.inv(new_frame) @ identified.g_st0)
    tracker = np.eye(4)
    tracker[:3, :3], tracker[:3, 3] = base.rotation, base.translation
    _fixed_link(root, TRACKER_LINK, base_name, np.linalg.inv(tracker))
    notes = [f'{TARGET_LINK} (on {tip}) is the measured target; {TRACKER_LINK} (on '
             f'{base_name}) is the measurement frame; joint zero offsets are folded into the '
             'origins of the joints after them']
    chosen = resolved(model)
    if isinstance(chosen, HasResidualStage) and chosen.has_residual():
        notes.append(f"the {chosen.method} model's non-geometric correction (its residual "
                     'stage) cannot go into a URDF: the URDF has the geometric model only')
    if chosen.compliance_ is not None:
        notes.append(f"the {chosen.method} model's joint compliance under gravity cannot go "
                     'into a URDF: the URDF has the unloaded geometry')
    if chosen.readings_ is not None:
        notes.append(f"the {chosen.method} model's once-per-turn reading errors of "
                     + ', '.join(robot.joint_names[joint] for joint in chosen.readings_.joints)
                     + ' cannot go into a URDF: correct those joint states by them first')
    scaled = [f'{identified.joint_names[joint]} {scale:.6f}'
              for joint, scale in zip(identified.prismatic_joints, identified.reading_scales)
              if abs(scale - 1.0) > MATCH_TOLERANCE]
    if scaled:
        notes.append('the identified scale of the readings of ' + ', '.join(scaled)
                     + ' cannot go into a URDF: multiply those joint states by it')
    joint_range = chosen.joint_range_
    if joint_range is not None and joint_range.narrow.any():
        notes.append('the model fades its correction beyond the trained range of '
                     + ', '.join(name for name, narrow in zip(robot.joint_names,
                                                              joint_range.narrow) if narrow)
                     + '; the URDF applies it everywhere')
    root.insert(0, ElementTree.Comment(f' calibrated by calib_ros export-urdf ({chosen.method} '
                                       f'model); {"; ".join(notes)} '))
    return ElementTree.tostring(root, encoding='unicode') + '\n', notes
