# Copyright 2026 The calib_ros Authors
# SPDX-License-Identifier: Apache-2.0

"""
Managed nodes (the ROS 2 node lifecycle): what a transition makes, its inverse takes away.

Machine controllers bring their nodes up in order through the managed lifecycle, as nav2 and
ros2_control do. Every calib_ros node is a :class:`ManagedNode`:

* **configure** reads the robot and the parameters, and opens what the node reads or writes
  (the sample store, the CAN bus, the file); its publishers exist from here on, silent;
* **activate** makes the subscriptions, timers, services and companion nodes, and the
  publishers publish;
* **deactivate** takes away everything activate made, and the publishers fall silent; the
  store stays open;
* **cleanup** takes away everything configure made, and closes the files and buses;
* **shutdown** does what is left of both, from any state.

Every publisher of a managed node is an ``rclpy`` lifecycle publisher: an unconfigured or
inactive node publishes nothing. A configure that fails leaves the node unconfigured, the
reason in its log (``cannot configure: ...``), and what it had made taken away again.

The parameter ``autostart`` (default true) takes the node through configure and activate as it
starts, so ``ros2 run`` gives a working node as a plain one would; a failure there is the
node's ``cannot start: ...`` (:func:`calib_ros.ros.framework.executable.run_node`). With
``autostart`` false the node waits, unconfigured, for ``ros2 lifecycle set`` or a launch
file's ``ChangeState`` events (``launch/calibration.launch.py``).
"""

import traceback

from calib_ros.errors import CalibRosError, ConfigError
from calib_ros.ros.framework.params import ParameterDeclarations
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.lifecycle.publisher import LifecyclePublisher

RCLError = rclpy_implementation.RCLError
SUCCESS, FAILURE, ERROR = (TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE,
                           TransitionCallbackReturn.ERROR)
#: What a bad configuration raises: the transition fails, and the node says why.
REFUSALS = (CalibRosError, ValueError, OSError)


class ManagedNode(LifecycleNode):
    """
    A lifecycle node whose subclasses say what configure and activate do, and nothing else.

    Subclasses implement :meth:`configure` and :meth:`activate`, and, where they hold more
    than ROS entities (a thread, a file, a worker process), :meth:`deactivate` and
    :meth:`cleanup`. The publishers, subscriptions, timers, services and clients that a
    transition makes are recorded and destroyed by its inverse, newest first.
    ``self.params`` declares the parameters; a parameter declared again at a second configure
    keeps its value.
    """

    def __init__(self, node_name, **kwargs):
        super().__init__(node_name, **kwargs)
        self.params = ParameterDeclarations(self)
        self.add_on_set_parameters_callback(self.params.validate)
        self.add_post_set_parameters_callback(self._parameters_set)
        self._guard_change_state()
        self._made = {'configure': [], 'activate': []}
        self._in_place = {'configure': False, 'activate': False}
        self._making = None
        #: Why the last transition failed ('' while none has).
        self.failure = ''
        autostart = self.params.declare(
            'autostart', True, 'Configure and activate at start (false: wait unconfigured for '
            'the lifecycle transitions of ros2 lifecycle or a launch file).', read_only=True)
        if autostart:
            for transition in (self.trigger_configure, self.trigger_activate):
                if transition() != SUCCESS:
                    self._take_down()
                    raise ConfigError(self.failure)

    def _guard_change_state(self) -> None:
        """
        Refuse a transition that the current state does not have, instead of dying of it.

        rclpy's change_state service raises out of the executor for a transition id the state
        has not (``ros2 lifecycle set`` checks first; launch's ChangeState and a raw service
        call do not), and that ends the node's process.
        """
        service = self._service_change_state
        change = service.callback

        def change_state(request, response):
            try:
                return change(request, response)
            except RCLError as err:
                self.get_logger().warning(f'change_state refused: transition '
                                          f'{request.transition.id} from {self.state_label}: '
                                          f'{err}')
                response.success = False
                return response
        service.callback = change_state

    # -- what subclasses say -----------------------------------------------------------------
    def configure(self) -> None:
        """Read the parameters and open what the node uses; raise a refusal if it cannot."""

    def activate(self) -> None:
        """Make the subscriptions, timers and services."""

    def deactivate(self) -> None:
        """Stop what activate started besides ROS entities (threads); before they go."""

    def cleanup(self) -> None:
        """Close what configure opened besides ROS entities (files, buses, processes)."""

    def parameters_changed(self, parameters) -> None:
        """Apply ``parameters`` (rclpy.Parameter), just set; called only while configured."""

    def _parameters_set(self, parameters):
        # Not during configure, whose declarations set them: it reads them as it goes.
        if self.state_label in ('inactive', 'active'):
            self.parameters_changed(parameters)

    @property
    def state_label(self) -> str:
        """Return the lifecycle state: 'unconfigured', 'inactive', 'active' or 'finalized'."""
        return self._state_machine.current_state[1]

    # -- the entities a transition makes -----------------------------------------------------
    def create_publisher(self, *args, **kwargs):
        if getattr(self, '_making', None) is None:
            # rclpy's own (parameter events, the lifecycle's transition events): always on.
            return super().create_publisher(*args, **kwargs)
        kwargs['publisher_class'] = LifecyclePublisher
        publisher = super().create_publisher(*args, **kwargs)
        self.add_managed_entity(publisher)
        return self._record(publisher, self.destroy_lifecycle_publisher)

    def create_subscription(self, *args, **kwargs):
        return self._record(super().create_subscription(*args, **kwargs),
                            self.destroy_subscription)

    def create_timer(self, *args, **kwargs):
        return self._record(super().create_timer(*args, **kwargs), self.destroy_timer)

    def create_service(self, *args, **kwargs):
        return self._record(super().create_service(*args, **kwargs), self.destroy_service)

    def create_client(self, *args, **kwargs):
        return self._record(super().create_client(*args, **kwargs), self.destroy_client)

    def _record(self, entity, destroy):
        if getattr(self, '_making', None) is not None:
            self._made[self._making].append((destroy, entity))
        return entity

    def _destroy_made(self, phase) -> None:
        made, self._made[phase] = self._made[phase], []
        for destroy, entity in reversed(made):
            destroy(entity)

    # -- the transitions -----------------------------------------------------------------------
    def on_configure(self, state) -> TransitionCallbackReturn:
        return self._run('configure', self.configure, self._undo_configure)

    def on_activate(self, state) -> TransitionCallbackReturn:
        outcome = self._run('activate', self.activate, self._undo_activate)
        if outcome == SUCCESS:
            super().on_activate(state)   # the publishers publish from here on
        return outcome

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self._undo_activate()
        return SUCCESS

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._undo_configure()
        return SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self._take_down()
        return SUCCESS

    def on_error(self, state) -> TransitionCallbackReturn:
        # After an unexpected exception in a transition (logged by _run): back to unconfigured
        # with nothing left over.
        self._take_down()
        return SUCCESS

    def _run(self, phase, action, undo) -> TransitionCallbackReturn:
        # In place from the start: whatever part of it was made, its undo takes away.
        self._in_place[phase] = True
        self._making = phase
        try:
            action()
        except REFUSALS as err:
            self.failure = f'{err}'
            self.get_logger().error(f'cannot {phase}: {err}')
            undo()
            return FAILURE
        except Exception as err:   # noqa: B902 - rclpy would swallow it without a word
            self.failure = f'{type(err).__name__}: {err}'
            self.get_logger().error(f'{phase} failed:\n{traceback.format_exc()}')
            return ERROR
        finally:
            self._making = None
        self.failure = ''
        return SUCCESS

    def _undo_activate(self) -> None:
        super().on_deactivate(None)   # the publishers fall silent first
        self.deactivate()
        self._destroy_made('activate')
        self._in_place['activate'] = False

    def _undo_configure(self) -> None:
        self.cleanup()
        self._destroy_made('configure')
        self._in_place['configure'] = False

    def _take_down(self) -> None:
        """Undo whatever of activate and configure is in place, activate first."""
        if self._in_place['activate']:
            self._undo_activate()
        if self._in_place['configure']:
            self._undo_configure()

    def destroy_node(self):
        """Take down what the transitions made (as a shutdown would), then the node."""
        self._take_down()
        super().destroy_node()
