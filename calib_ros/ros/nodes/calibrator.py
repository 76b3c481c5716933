# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
The calibrator node: pairs joint states and tracker points, stores samples, recalibrates.

Subscribes ``joint_states`` (sensor_msgs/JointState) and ``tracker/points``
(geometry_msgs/PointStamped); publishes ``calibrator/corrected_pose``,
``calibrator/corrected_pose_cov`` and ``calibrator/nominal_pose`` at ``publish_rate_hz`` (or
for every joint state), ``calibrator/report`` (std_msgs/String, JSON, transient local) after
each recalibration, ``calibrator/markers`` (visualization_msgs/MarkerArray, transient local)
and ``diagnostics``; serves ``calibrator/capture``, ``calibrator/recalibrate`` and
``calibrator/verify`` (std_srvs/Trigger). See msg_docs/ for every interface.

It guides the campaign (:mod:`calib_ros.ros.calibrator.campaign`): after each stored sample
it publishes the pose that would tell most now on ``calibrator/next_pose``
(sensor_msgs/JointState) and the campaign's status on ``calibrator/campaign`` (std_msgs/String,
JSON), both transient local, and answers ``calibrator/plan_next`` (std_srvs/Trigger) with
them. Its parameters are declared in :mod:`calib_ros.ros.calibrator.parameters`, its
``diagnostics`` status made in :mod:`calib_ros.ros.calibrator.diagnostics`.

Every sample stored after a model is activated is a check of it
(:mod:`calib_ros.ros.calibrator.model`): its error and the verdict after it go to the store,
the verdict to ``diagnostics`` and to ``calibrator/verify``'s answer.

Every message is paired. The inputs are taken on a thread of their own (``input_thread``):
it waits on the two subscriptions alone, not through the executor, whose rebuild of its wait
set at each message costs as much as the rest of the message's work; each time it drains what
has queued up on both inputs (:mod:`calib_ros.ros.wire.batching`) and hands it to the sensor path
(:mod:`calib_ros.ros.calibrator.inputs`), which publishes the poses of the newest joint state
when they are due and pairs the messages in batches, under the lock that the executor's
callbacks (capture, diagnostics, parameters) take too.

The solve runs on its own executor thread, so corrected poses keep flowing meanwhile: the
``recalibrate`` service belongs to a companion node, ``<name>_solver``, spun by its own
single-threaded executor; targets become compensated commands on another,
``<name>_commands``, so that they are answered during a solve too; and the fit itself runs
in a warm worker process
(:class:`calib_ros.worker.Worker`), which writes the HTML report after the answer is sent.
The worker starts once there is something to fit: at start if samples are stored, else with
the first one stored (or a recalibration asked for before).
rclpy's MultiThreadedExecutor lost joint states at a few hundred hertz where two
single-threaded executors deliver all of them (bench/README.md, Figures behind design choices).
"""

from collections import deque
import json
import sys
import threading

from calib_ros.errors import ConfigError, StorageError
from calib_ros.methods.registry import check_method
from calib_ros.ros.calibrator.campaign import CampaignGuidance, CurveMethod
from calib_ros.ros.calibrator.commands import CommandPath
from calib_ros.ros.calibrator.diagnostics import CalibratorDiagnostics
from calib_ros.ros.calibrator.heal import HEAL_CHECK_S, Healer
from calib_ros.ros.calibrator.inputs import InputPath, MAX_DEFER_S
from calib_ros.ros.calibrator.markers import CalibratorMarkers
from calib_ros.ros.calibrator.model import ActiveModel
from calib_ros.ros.calibrator.parameters import (
    declare_calibrator_parameters, guidance_config, health_config_of, method_settings_of,
    pairing_config, PAIRING_PARAMETERS)
from calib_ros.ros.calibrator.recalibration import Recalibrator
from calib_ros.ros.framework.executable import (
    companion_arguments, COMPANION_STOP_S, CompanionExecutors, run_node)
from calib_ros.ros.framework.lifecycle import ManagedNode
from calib_ros.ros.wire import qos
from calib_ros.ros.wire.batching import WaitThread
from calib_ros.worker import OnDemandWorker
from calib_ros.workflow.guidance import GuidanceConfig
from calib_ros.workflow.health import HealthConfig
from calib_ros.workflow.model_history import ModelHistory
from calib_ros.workflow.pairing import CaptureError, PairingConfig
from calib_ros.workflow.session import CalibrationSession
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

#: What the worker imports before its first job, so that the first answer comes in seconds.
WORKER_PRELOAD = ('calib_ros.workflow.recalibration', 'calib_ros.reporting.report')
#: How often (s) the guidance looks whether a sample was stored since it last planned.
PLAN_CHECK_S = 0.25
#: How often (s) the way to the next pose is shown (calibrator/next_pose_marker) for an arm
#: steered by hand.
STEER_PERIOD_S = 0.5


class CalibratorNode(ManagedNode):
    """
    Pairs, stores, recalibrates, and publishes corrected poses.

    A managed node (:mod:`calib_ros.ros.framework.lifecycle`): configure reads the robot, opens the
    sample store and loads the model; activate subscribes, serves and starts the solver's
    and the commands' companion nodes; deactivate stops them, after the recalibration in
    progress has answered, and keeps the store open; cleanup closes it.
    """

    def __init__(self, **kwargs):
        # The companions share this node's remappings: those of the command line and of
        # the caller (set before the node's own start, which may activate it).
        self._companion_args = companion_arguments([*sys.argv, *(kwargs.get('cli_args') or ())])
        self._companions = CompanionExecutors()
        self.companion_nodes = ()
        super().__init__('calibrator', **kwargs)

    def configure(self):
        self._kinematics = self.params.declare_robot()
        self._frame_id, data_dir, self._model_path = declare_calibrator_parameters(
            self.params, self._kinematics.name, self._method_refusal)

        # The session (pairer, counts) is fed on the input thread and read or captured from
        # the executor's callbacks: each holds this lock.
        self._inputs_lock = threading.RLock()
        # The calibrator alone writes its data directory: a second one is refused at start.
        self._session = CalibrationSession(data_dir, self._kinematics, self._pairing_config(),
                                           self._get('auto_capture'), exclusive=True)
        self._active = ActiveModel(self._session, ModelHistory(self._model_path),
                                   self._kinematics, self.get_logger(), self.health_config,
                                   lambda: self._markers.publish())
        self._inputs = InputPath(self, self._session, self._inputs_lock, self._kinematics,
                                 self._frame_id, lambda: self._active.model,
                                 lambda: self._active.position_variance)
        self._healer = Healer(self, self._get('heal'))
        self.parameters_changed([])
        self._worker = OnDemandWorker(WORKER_PRELOAD, name='calibrator-solver')
        if len(self._session.store):
            self._worker.start()
        self._worker_outcomes = deque()   # (level, text) from the worker's answer thread
        self._recalibrator = Recalibrator(self, self._worker_outcomes)
        self._markers = CalibratorMarkers(self, self._session.store, self._frame_id,
                                          self._active.snapshot, self._get)
        self._guidance = CampaignGuidance(self, self._kinematics, self._session.store,
                                          self._worker_outcomes, self._guidance_config())
        self._report_pub = self.create_publisher(String, 'calibrator/report', qos.LATCHED)
        self._diagnostics = CalibratorDiagnostics(self, self._session, self._inputs_lock,
                                                  self._active, self._guidance, self._healer)
        if not self._active.load():
            self._markers.publish()
        self.get_logger().info(f'robot {self._kinematics.name} (joints '
                               f'{", ".join(self._kinematics.joint_names)}); data_dir '
                               f'{data_dir}: {len(self._session.store)} samples stored; '
                               f'model_path {self._model_path}')

    def activate(self):
        companion_args = self._companion_args
        poll_hz = self._get('input_poll_hz')
        threaded = poll_hz == 0 and self._get('input_thread')
        self.inbox_node, inputs, self._input_thread = None, self, None
        if poll_hz > 0 or threaded:
            # The subscriptions belong to a node that no executor spins, so a message does not
            # wake this node's executor: a timer of it or the input thread takes what queued.
            self.inbox_node = Node(f'{self.get_name()}_inbox', namespace=self.get_namespace(),
                                   context=self.context, cli_args=companion_args,
                                   use_global_arguments=False, start_parameter_services=False)
            inputs = self.inbox_node
        if poll_hz > 0:
            self.create_timer(1.0 / poll_hz, lambda: self._inputs.ingest([], []))
        ingest = self._inputs.ingest
        joint_sub = inputs.create_subscription(
            JointState, 'joint_states', lambda data: ingest([data], []), qos.SENSOR_INPUT,
            raw=True)
        point_sub = inputs.create_subscription(
            PointStamped, 'tracker/points', lambda data: ingest([], [data]), qos.SENSOR_INPUT,
            raw=True)
        self._inputs.attach(joint_sub, point_sub)
        if threaded:
            self._input_thread = WaitThread(self.inbox_node, (joint_sub, point_sub),
                                            lambda: ingest([], []), 'calibrator-inputs')
        self.create_service(Trigger, 'calibrator/capture', self._on_capture)
        self.create_service(Trigger, 'calibrator/verify', self._on_verify)
        self.create_service(Trigger, 'calibrator/plan_next', self._on_plan_next)
        self.create_timer(PLAN_CHECK_S, lambda: self._guidance.plan_if_stored(
            self._guidance_config(), self._get('pose_tolerance'),
            self._curve_method))
        self.create_timer(STEER_PERIOD_S, self._steer)
        self.create_timer(1.0, self._each_second)
        # The solver shares this node's namespace and remappings, so 'calibrator/recalibrate'
        # resolves alike, but not a rename of the node (launch renames every node of a process).
        self.solver_node = Node(
            f'{self.get_name()}_solver', namespace=self.get_namespace(), context=self.context,
            cli_args=companion_args, use_global_arguments=False)
        self.solver_node.create_service(Trigger, 'calibrator/recalibrate', self._on_recalibrate)
        # A heal solves in the worker too: beside the recalibration, one at a time.
        self.solver_node.create_service(Trigger, 'calibrator/heal', self._on_heal)
        self.solver_node.create_timer(HEAL_CHECK_S, self._healer.run_requested)
        # Targets -> commands on a node and executor of their own (calibrator_commands). A
        # solve takes milliseconds here, so it is off the sensor path too.
        self.commands_node = Node(
            f'{self.get_name()}_commands', namespace=self.get_namespace(),
            context=self.context, cli_args=companion_args, use_global_arguments=False,
            start_parameter_services=False)
        CommandPath(self.commands_node, self._kinematics, self._frame_id, self._inputs,
                    lambda: self._active.model)
        self.companion_nodes = (self.solver_node, self.commands_node)
        self._companions.start(self.companion_nodes)
        self._markers.draw_soon()   # what configure drew, drawn again now that it is heard

    def deactivate(self):
        """Stop the input thread and the companions (a recalibration answers first)."""
        self._stop_input_thread()
        self._input_thread = None
        if not self._companions.stop():
            # Destroying a node under an executor that still waits on it is a use after
            # free in rcl: leave them to the process's exit instead.
            self.get_logger().error(f'a companion executor did not stop within '
                                    f'{COMPANION_STOP_S:.0f} s; leaving its node')
        else:
            for node in self.companion_nodes:
                node.destroy_node()
        self.companion_nodes = ()
        inbox, self.inbox_node = getattr(self, 'inbox_node', None), None
        if inbox is not None:
            inbox.destroy_node()

    def _stop_input_thread(self):
        thread = getattr(self, '_input_thread', None)   # none before activate, or polled
        if thread is not None and not thread.stop():
            self.get_logger().error('the input thread did not stop')

    def cleanup(self):
        """Stop the workers and close the sample store."""
        for part in ('_worker', '_guidance', '_session'):
            if hasattr(self, part):
                getattr(self, part).close()
                delattr(self, part)

    # -- parameters ------------------------------------------------------------------------------
    def _get(self, name):
        return self.get_parameter(name).value

    def _pairing_config(self) -> PairingConfig:
        return pairing_config(self._get)

    def _method_refusal(self, method):
        """Return why ``method`` cannot calibrate this node's robot, or None."""
        try:
            check_method(method, self._kinematics)
        except ConfigError as err:
            return str(err)
        return None

    def parameters_changed(self, parameters):
        self._guidance_cached = None   # read four times a second: made again when set
        self._health_cached = None     # read at each check
        with self._inputs_lock:
            if any(p.name in PAIRING_PARAMETERS for p in parameters):
                self._session.pairer.config = self._pairing_config()
            self._session.auto_capture = self._get('auto_capture')
            self._inputs.set_publish_rate(self._get('publish_rate_hz'))
            self._healer.policy = self._get('heal')

    def _method_settings(self) -> dict:
        """Return the method's keyword arguments for the parameters (:mod:`method_settings`)."""
        return method_settings_of(self._get)

    def _curve_method(self):
        """Return the :class:`CurveMethod` of the learning curve; None if none is measured."""
        if not self._get('plan_learning_curve'):
            return None
        return CurveMethod(self._get('method'), self._method_settings(), self._get('seed'))

    # -- what the heal and the recalibration (Healer, Recalibrator) use --------------------------
    def health_config(self) -> HealthConfig:
        """Return the model health's configuration, made again only after a parameter set."""
        if self._health_cached is None:
            self._health_cached = health_config_of(self._get)
        return self._health_cached

    @property
    def session(self) -> CalibrationSession:
        """Return the calibration session, which holds the sample store."""
        return self._session

    @property
    def worker(self) -> OnDemandWorker:
        """Return the solver's worker process."""
        return self._worker

    @property
    def kinematics(self):
        """Return the robot."""
        return self._kinematics

    @property
    def history(self) -> ModelHistory:
        """Return the active model's file and the history of the accepted ones."""
        return self._active.history

    def active_model(self) -> tuple:
        """Return (model id, model document) of the active model ('', None: none)."""
        return self._active.identity()

    def activate_model(self, model, model_id, document, report=None) -> None:
        """Make a recalibrated or healed model the active one (:meth:`ActiveModel.activate`)."""
        self._active.activate(model, model_id, document, report)

    def recalibration_settings(self) -> dict:
        """Return the recalibration's keyword arguments of the parameters (recalibrate)."""
        get = self._get
        return {'method': get('method'), 'settings': self._method_settings(),
                'test_fraction': get('test_fraction'), 'seed': get('seed'),
                'min_samples': get('min_samples'), 'pose_tolerance': get('pose_tolerance')}

    def publish_report(self, report: dict) -> None:
        """Publish ``report`` on calibrator/report."""
        self._report_pub.publish(String(data=json.dumps(report)))

    def _on_heal(self, request, response):
        """Heal the active model from its check dwells since the change (calibrator_heal)."""
        response.success, response.message = self._healer.heal()
        if not response.success:
            self.get_logger().warning(f'calibrator/heal: {response.message}')
        return response

    def _guidance_config(self) -> GuidanceConfig:
        """Return the guidance's configuration, made again only after a parameter or model."""
        variance = self._active.position_variance
        key = variance.tobytes()
        if self._guidance_cached is None or self._guidance_cached[0] != key:
            self._guidance_cached = (key, guidance_config(self._get, variance))
        return self._guidance_cached[1]

    def _on_plan_next(self, request, response):
        """Answer with the next pose, its expected gain and the predicted error, as JSON."""
        with self._inputs_lock:
            self._inputs.process_pending()   # the samples up to the call count
        response.success = True
        response.message = json.dumps(self._guidance.plan(
            self._guidance_config(), self._get('pose_tolerance'), self._curve_method))
        return response

    def _steer(self):
        """Show the way from the readings now to the next pose (an arm steered by hand)."""
        model = self._active.model
        self._guidance.steer(self._inputs.last_joints,
                             self._kinematics.position if model is None else model.predict,
                             self._frame_id, self._get('pose_tolerance'))

    # -- services --------------------------------------------------------------------------------
    def _on_capture(self, request, response):
        try:
            with self._inputs_lock:
                self._inputs.process_pending()   # the messages up to the call are the window's
                sample_id, sample = self._session.capture()
        except (CaptureError, StorageError) as err:
            response.success, response.message = False, f'cannot capture: {err}'
            return response
        self._inputs.log_sample(sample_id, sample)
        response.success = True
        response.message = (f'sample {sample_id} stored: {sample.n_joint_states} joint states, '
                            f'{sample.n_points} points')
        return response

    def _on_recalibrate(self, request, response):
        """Recalibrate on every stored sample (calibrator_recalibration); answer the report."""
        response.success, response.message = self._recalibrator.recalibrate()
        return response

    # -- diagnostics -----------------------------------------------------------------------------
    def _each_second(self):
        """Warm the worker, log its outcomes, check the model, then publish ``diagnostics``."""
        if self._input_thread is not None and self._input_thread.error is not None:
            raise self._input_thread.error   # the input thread has stopped: so does the node
        if not self._worker.started and len(self._session.store):
            try:
                self._worker.start()   # warm before the first recalibration is asked for
            except OSError as err:   # a recalibration says so too
                self.get_logger().error(f'cannot start the solver worker: {err}',
                                        throttle_duration_sec=10.0)
        while self._worker_outcomes:
            level, text = self._worker_outcomes.popleft()
            getattr(self.get_logger(), level)(text)
        # New checks, or samples the markers do not show yet (one stored after the markers'
        # last read, one that is not a check): the markers show them within a period.
        active = self._active
        checked = active.check()
        health = active.health
        self._healer.request_if_due(active.model_id, health,
                                    None if health is None else health.checks)
        self._markers.note(checked)
        self._markers.publish_if_due()
        with self._inputs_lock:
            if self._inputs.pending_age() >= MAX_DEFER_S:
                self._inputs.process_pending()   # the inputs went quiet: nothing else will
        self._diagnostics.publish()

    def _on_verify(self, request, response):
        """Answer with the active model's health verdict as JSON (checks up to the call)."""
        with self._inputs_lock:
            self._inputs.process_pending()   # the samples up to the call are checked
        response.success, response.message = self._active.verdict()
        return response

    def interrupt_work(self):
        """Stop the input thread and the workers (a recalibration waiting fails at once)."""
        self._stop_input_thread()
        if hasattr(self, '_worker'):
            self._worker.close(timeout=1.0)
        if hasattr(self, '_guidance'):
            self._guidance.close()


def main(args=None):
    """Run the calibrator node (``ros2 run calib_ros calibrator``)."""
    run_node(CalibratorNode, args)


if __name__ == '__main__':
    main()
