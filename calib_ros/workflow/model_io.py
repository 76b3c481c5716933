# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The model file: versioned JSON, never pickle, written atomically.

Top-level keys: ``format`` ("calib_ros-model"), ``version``, ``method``, ``robot``,
``joint_names``, ``units``, ``created`` (ISO 8601 UTC; ``SOURCE_DATE_EPOCH`` fixes it so the
same seed gives the same file bit for bit), ``data`` (sample count and SHA-256 fingerprint of
the training samples), ``training`` (metrics on the training samples, mm) and ``model`` (the
method's own state: settings, seed, identified parameters, ELGA summary, residual weights).

Version 6 holds every key of a method's state, null where a stage did not run; a stage
gate's ``kept`` is the list of the stages it kept, whatever the method; a serial arm's
constant errors hold each prismatic joint's scale, and its least squares the once-per-turn
reading errors. Older files, written before some stages existed, lack the keys of those
stages; :func:`migrate` brings them to version 6 as they are
read, a version at a time, by the file's own steps and by its method's (the ``migrations``
of its spec, for a healed model's inner models too), so the methods read one layout.
"""

import copy
import datetime
import json
import os
from pathlib import Path

from calib_ros.errors import ModelFileError
from calib_ros.kinematics.roof_bolter import RoofBolterKinematics
from calib_ros.methods.healed import HealedModel
from calib_ros.methods.registry import method_specs
from calib_ros.methods.stage_cv import candidate_label
from calib_ros.workflow.dataset import atomic_write_text
from calib_ros.workflow.storage import storage_error

FORMAT = 'calib_ros-model'
VERSION = 6
SUPPORTED_VERSIONS = (1, 2, 3, 4, 5, 6)
UNITS = {'length': 'm', 'angle': 'rad', 'metrics': 'mm'}


def creation_time() -> str:
    """Now in UTC, or ``SOURCE_DATE_EPOCH`` when set (reproducible builds convention)."""
    epoch = os.environ.get('SOURCE_DATE_EPOCH')
    if epoch is not None:
        stamp = datetime.datetime.fromtimestamp(int(epoch), tz=datetime.timezone.utc)
    else:
        stamp = datetime.datetime.now(tz=datetime.timezone.utc).replace(microsecond=0)
    return stamp.isoformat().replace('+00:00', 'Z')


def model_document(model, dataset, training_metrics: dict) -> dict:
    """Return the whole model file content for a fitted ``model`` trained on ``dataset``."""
    return {
        'format': FORMAT,
        'version': VERSION,
        'method': model.method,
        'robot': model.kinematics.name,
        'joint_names': list(model.kinematics.joint_names),
        'units': UNITS,
        'created': creation_time(),
        'data': {'n': len(dataset), 'sha256': dataset.fingerprint()},
        'training': training_metrics,
        'model': model.to_dict(),
    }


def dumps(document: dict) -> str:
    """Serialize deterministically: sorted keys, shortest round-trip floats."""
    return json.dumps(document, sort_keys=True, indent=1, allow_nan=False) + '\n'


def save_model(document: dict, path) -> None:
    """
    Write the model file atomically (temporary file, fsync, rename).

    A write that fails (the disk full, the file system read-only) leaves the file as it was,
    and raises a :class:`~calib_ros.errors.StorageError` that names the cause.
    """
    try:
        atomic_write_text(path, dumps(document))
    except OSError as err:
        raise storage_error(err, path, 'write the model file') from err


def read_document(path) -> dict:
    """Read and check the envelope of a model file; ModelFileError says what is wrong."""
    path = Path(path)
    try:
        document = json.loads(path.read_text(encoding='utf-8'))
    except OSError as err:
        raise ModelFileError(f'{path}: cannot read the model file: {err}') from err
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ModelFileError(f'{path}: not a JSON model file: {err}') from err
    check_envelope(document, path)
    return document


def check_envelope(document, source) -> None:
    """Raise ModelFileError unless ``document`` is a model file of a supported version."""
    if not isinstance(document, dict) or document.get('format') != FORMAT:
        raise ModelFileError(f'{source}: not a calib_ros model file (expected "format": '
                             f'"{FORMAT}")')
    version = document.get('version')
    if version not in SUPPORTED_VERSIONS:
        raise ModelFileError(f'{source}: model file version {version!r} is not supported; '
                             f'this calib_ros reads versions {list(SUPPORTED_VERSIONS)}')
    for key in ('method', 'robot', 'joint_names', 'model'):
        if key not in document:
            raise ModelFileError(f'{source}: malformed model file: missing "{key}"')


def _from_version_1(document: dict) -> None:
    """
    Bring a version-1 model file to version 2, in place.

    A version-1 file lacks what the stages added since wrote: the stage gates' CV
    (``stage_cv``: none, as no gate ran) and a serial arm's trained joint range (a range that
    fades nothing); what each method's own stages added, its spec's step for version 1 adds.
    """
    state = document['model']
    n_joints = len(document['joint_names'])
    state.setdefault('stage_cv', None)
    if 'nominal_arm' in state:   # a serial arm's model: trained ranges were added later
        state.setdefault('joint_range', {'low': [0.0] * n_joints, 'high': [0.0] * n_joints,
                                         'narrow': [False] * n_joints})


def _from_version_2(document: dict) -> None:
    """
    Bring a version-2 model file to version 3, in place.

    Version 3 gates also judge beyond the trained ranges, and the serial arms' gate has more
    candidates. A version-2 file's gates judged on poses left out alone: no extrapolation
    folds, nothing vetoed, no residual candidate judged beyond the range; its constant
    errors were the combinations above the noise or a prior, and chosen where kept.
    """
    state = document['model']
    gate = state.get('stage_cv')
    if 'residual_cv' in state:
        state.setdefault('residual_beyond', None)
    if gate is None:
        return
    if 'constant_errors' in gate:     # a serial arm's constant errors (lm*, adjoint-*)
        geometry = 'combinations' if gate['prior_std'] is None else 'prior'
        gate.setdefault('geometry', geometry)
        gate.setdefault('chosen', candidate_label(geometry, gate['prior_std'])
                        if gate['kept'] else 'rigid')
        gate.setdefault('candidates', [])
        gate.setdefault('extrapolation_folds', 0)
    else:                             # the roof bolter's least squares, or ELGA's stages
        gate.setdefault('extrapolation', None)
        gate.setdefault('vetoed', {} if 'nominal' in gate else None)


def _from_version_3(document: dict) -> None:
    """
    Bring a version-3 model file to version 4, in place.

    A version-3 gate of the serial arms' constant errors, or of the roof bolter's least
    squares, said whether its stage was kept (true or false); ELGA's listed its stages. Version
    4 lists the kept stages in every gate. A healed model's inner model is brought too.
    """
    state = _method_states(document)[-1][1]
    gate = state.get('stage_cv')
    if gate is not None and isinstance(gate['kept'], bool):
        stage = 'constant_errors' if 'constant_errors' in gate else 'least_squares'
        gate['kept'] = ['rigid', stage] if gate['kept'] else ['rigid']


#: Each version's step to the next, where the file's layout changed (a method's own steps
#: are its spec's).
_MIGRATIONS = {1: _from_version_1, 2: _from_version_2, 3: _from_version_3}


def _method_states(document) -> list:
    """Return [(method, state)] of the file's model and of each model a healed one wraps."""
    method, state = document['method'], document['model']
    states = [(method, state)]
    while method == HealedModel.method:
        method, state = state['inner_method'], state['inner']
        states.append((method, state))
    return states


def _readable() -> dict:
    """Return {method: MethodSpec} of the methods whose model files are their own."""
    return {name: spec for name, spec in method_specs().items() if spec.read is not None}


def migrate(document: dict) -> dict:
    """Return ``document`` as a model file of :data:`VERSION` (a copy, if it was older)."""
    if document.get('version') == VERSION:
        return document
    document = copy.deepcopy(document)
    readable = _readable()
    while document['version'] != VERSION:
        if document['version'] in _MIGRATIONS:
            _MIGRATIONS[document['version']](document)
        for method, state in _method_states(document):
            own = readable.get(method)
            if own is not None and document['version'] in own.migrations:
                own.migrations[document['version']](state)
        document['version'] += 1
    return document


def load_model(path, robot=None):
    """
    Load a fitted calibration method from a model file.

    Raises ModelFileError for an unknown version or method, a malformed file, or a model of
    another robot than ``robot`` (a RoofBolterKinematics or SerialArm; default the roof bolter).
    """
    return model_from_document(read_document(path), robot, path)


def model_from_document(document: dict, robot=None, source='model'):
    """Rebuild the fitted method of a model document (checked as :func:`load_model` does)."""
    check_envelope(document, source)
    kinematics = robot if robot is not None else RoofBolterKinematics()
    method = document['method']
    if method not in _readable() and method != HealedModel.method:
        raise ModelFileError(f'{source}: unknown method {method!r}; known: '
                             f'{sorted([*_readable(), HealedModel.method])}')
    if document['robot'] != kinematics.name or \
            list(document['joint_names']) != list(kinematics.joint_names):
        raise ModelFileError(f'{source}: the model is for robot {document["robot"]!r} with '
                             f'joints {document["joint_names"]}, expected {kinematics.name!r} '
                             f'with {list(kinematics.joint_names)}')
    try:
        state = migrate(document)['model']
    except (KeyError, TypeError, AttributeError) as err:
        raise ModelFileError(f'{source}: malformed model file of version '
                             f'{document["version"]}: {err!r} missing or wrong') from err
    try:
        return _model_of(method, state, kinematics)
    except ModelFileError as err:
        raise ModelFileError(f'{source}: {err}') from err


def _model_of(method, state, kinematics):
    """Return the fitted method ``method`` of a model file's ``state``; a heal, by its inner."""
    if method != HealedModel.method:
        return _readable()[method].read(state, method, kinematics)
    inner_method = state.get('inner_method') if isinstance(state, dict) else None
    if inner_method not in [*_readable(), HealedModel.method]:
        raise ModelFileError(f'healed model: inner_method must name a method, got '
                             f'{inner_method!r}')
    return HealedModel.from_dict(state, _model_of(state['inner_method'], state['inner'],
                                                  kinematics))
