# Copyright 2026 pneumatic_servo maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The node shells' ROS-free logic: parameters, the controller swap, the start gate."""

import math

import pytest

from pneumatic_servo.control.registry import make_controller
from pneumatic_servo.experiment.runner import RunConfig
from pneumatic_servo.graph import node_params as npar
from pneumatic_servo.graph import params as gparams
from pneumatic_servo.graph import params_file as pfile
from pneumatic_servo.graph.lockstep import StampMatcher, StartGate
from pneumatic_servo.loop.switching import ControllerCore
from pneumatic_servo.model.params import load_cylinder
from pneumatic_servo.resources import config_path
from pneumatic_servo.signals import Reference, Sample

HFC = load_cylinder('hfc')
MS = 1_000_000  # ns


# ------------------------------------------------------------------------------------------
# parameters
# ------------------------------------------------------------------------------------------

def controller_params(values=None):
    specs = npar.controller_specs()
    return gparams.ParamSet(specs, npar.controller_builder(specs), values)


def test_spec_rejections_name_parameter_value_and_range():
    zoh = next(s for s in npar.controller_specs() if s.name == 'zoh_ms')
    with pytest.raises(gparams.ParamError, match=r'zoh_ms = 1001 is out of range \[0, 1000\] ms'):
        zoh.check(1001)
    with pytest.raises(gparams.ParamError, match=r'zoh_ms = 2\.5 must be an integer'):
        zoh.check(2.5)
    ctrl = next(s for s in npar.controller_specs() if s.name == 'controller')
    with pytest.raises(gparams.ParamError,
                       match=r"controller = 'pid' is not allowed: one of smc3"):
        ctrl.check('pid')
    mass = next(s for s in npar.plant_specs() if s.name == 'mass_kg')
    with pytest.raises(gparams.ParamError, match='mass_kg = nan must be finite'):
        mass.check(math.nan)
    with pytest.raises(gparams.ParamError, match='must be true or false'):
        next(s for s in npar.plant_specs() if s.name == 'lockstep').check(1)


def test_gain_ranges_come_from_the_controllers_table_and_rules_from_its_loader():
    params = controller_params()
    p = params.propose({'smc3.omega': -1.0})
    assert not p.ok
    assert 'smc3.omega = -1.0 is out of range [0.1, 10000] rad/s' in p.reason
    p = params.propose({'smc3.omega': 0.05})    # below the table's bound (1/omega**3 finite)
    assert not p.ok and 'out of range [0.1, 10000] rad/s' in p.reason
    assert params.propose({'smc3.omega': 0.1}).ok
    spec = {s.name: s for s in npar.controller_specs()}['smc3.omega']
    assert (spec.low, spec.high, spec.unit) == (0.1, 1e4, 'rad/s')
    p = params.propose({'smc7.beta': 0.0001})   # below eps = 0.5 mm: beta must enclose eps
    assert not p.ok and 'smc7.beta = 0.0001 m must exceed smc7.eps' in p.reason


def test_multi_parameter_change_is_atomic():
    params = controller_params()
    before_values, before_config = dict(params.values), params.config
    # a valid controller change together with an invalid gain: nothing applies
    p = params.propose({'controller': 'smc7', 'zoh_ms': 5, 'smc7.tau': -0.5})
    assert not p.ok and 'tau' in p.reason
    assert params.values == before_values and params.config is before_config
    with pytest.raises(ValueError, match='refused'):
        params.commit(p)
    # the same change without the bad gain applies as a whole
    p = params.propose({'controller': 'smc7', 'zoh_ms': 5, 'smc7.tau': 0.02})
    assert p.ok
    cfg = params.commit(p)
    assert (cfg.controller, cfg.zoh_ms, cfg.gains['smc7']['tau']) == ('smc7', 5, 0.02)
    assert params.values['controller'] == 'smc7'


def test_beta_and_eps_changed_together_are_checked_together():
    # raising eps above the current beta is only valid together with a larger beta
    params = controller_params()
    assert not params.propose({'smc7.eps': 0.003}).ok
    assert params.propose({'smc7.eps': 0.003, 'smc7.beta': 0.004}).ok


def test_dvmpc_follows_the_published_table_of_the_new_hold_unless_a_weight_is_set():
    from pneumatic_servo.control.dvmpc.controller import load_settings
    params = controller_params()
    assert params.values['dvmpc.w_du'] == load_settings('hfc', 1).w_du   # zoh 0: the 1 ms entry
    cfg = params.commit(params.propose({'controller': 'dvmpc', 'zoh_ms': 10}))
    assert cfg.overrides() == {}    # so make_controller takes the 10 ms table
    assert not params.propose({'zoh_ms': 3}).ok    # no published table for a 3 ms hold
    cfg = params.commit(params.propose({'dvmpc.w_v': 1e-7}))
    assert cfg.overrides() == {'w_v': 1e-7}
    p = params.propose({'dvmpc.solver': 'simplex'})
    assert not p.ok and 'dvmpc.solver' in p.reason


def test_read_only_parameters_refuse_at_runtime_but_not_at_start():
    params = controller_params()
    p = params.propose({'cylinder': 'lfc'})
    assert not p.ok and 'cylinder is read-only at runtime' in p.reason and "'hfc'" in p.reason
    assert params.propose({'cylinder': 'lfc'}, at_start=True).ok
    assert params.propose({'cylinder': 'hfc'}).ok  # unchanged value is no change


def test_unknown_parameter_is_refused():
    p = controller_params().propose({'gain': 1.0})
    assert not p.ok and 'gain is not a parameter' in p.reason


def test_trajectory_params_string_is_validated_by_the_trajectory_factory():
    params = gparams.ParamSet(npar.trajectory_specs(), npar.build_trajectory_config)
    p = params.propose({'trajectory': 'sine', 'trajectory_params': '{amplitude: 0.9}'})
    assert not p.ok and 'leaves the stroke limits' in p.reason
    p = params.propose({'trajectory': 'sine', 'trajectory_params': '{amplitude: -1.0}'})
    assert not p.ok and 'amplitude = -1 is out of range' in p.reason
    p = params.propose({'trajectory_params': '{amplitude: 0.01}'})   # not a multistep parameter
    assert not p.ok and 'unknown parameter(s) amplitude' in p.reason
    assert not params.propose({'trajectory_params': '[1, 2]'}).ok
    assert not params.propose({'trajectory_params': '{a: [}'}).ok
    p = params.propose({'trajectory': 'sine', 'trajectory_params': '{frequency_hz: 1.0}'})
    assert p.ok and p.config.run.trajectory_params == {'frequency_hz': 1.0}


def test_trajectory_params_round_trip():
    text = npar.format_trajectory_params({'targets': [0.3, 0.4], 'hold': 1.0})
    assert npar.parse_trajectory_params(text) == {'targets': (0.3, 0.4), 'hold': 1.0}
    assert npar.format_trajectory_params({}) == ''


# ------------------------------------------------------------------------------------------
# params files == the CLI's configuration
# ------------------------------------------------------------------------------------------

def test_sim_params_file_loads_into_the_cli_defaults():
    from pneumatic_servo.experiment.cli import _config, parser
    path = config_path('sim_params')
    values = pfile.check_params_file(path)
    run = pfile.run_config_from_params(values)
    args = parser().parse_args(['simulate', '--controller', run.controller, '--bag', 'unused'])
    assert run == _config(args, 'smc3') == RunConfig()
    # every node accepts its section at start
    for node, specs in pfile.SIM_NODES.items():
        builder = _BUILDERS[node] or npar.controller_builder(specs())
        assert gparams.ParamSet(specs(), builder, values[node]).config is not None


_BUILDERS = {'plant': npar.build_plant_config, 'trajectory': npar.build_trajectory_config,
             'controller': None, 'metrics': npar.build_metrics_config}


def test_a_gain_in_a_params_file_reaches_the_controller(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('controller:\n  ros__parameters: {controller: smc7, smc7: {beta: 0.003}}\n')
    values = pfile.check_params_file(f, ['controller'])
    cfg = controller_params(values['controller']).config
    assert cfg.overrides() == {'beta': 0.003}
    # the others stay at the gain file's values, as the runner's controllers have them
    for spec in npar.gain_specs():
        name, gain = spec.name.split('.')
        if (name, gain) != ('smc7', 'beta'):
            assert cfg.gains[name][gain] == spec.default


def test_params_file_precedence_and_errors(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters: {cylinder: lfc, zoh_ms: 5}\n'
                 'controller:\n  ros__parameters: {zoh_ms: 10, smc3: {omega: 30.0}}\n'
                 '/ns/plant:\n  ros__parameters: {mass_kg: 3.24}\n')
    assert pfile.read_params_file(f, 'controller') == {'cylinder': 'lfc', 'zoh_ms': 10,
                                                       'smc3.omega': 30.0}
    assert pfile.read_params_file(f, 'plant') == {'cylinder': 'lfc', 'zoh_ms': 5, 'mass_kg': 3.24}
    # a node's own entry wins over a wildcard even when the wildcard comes later (as rcl does:
    # checked with ros2 run on Jazzy), so launch overrides must name the node too
    f.write_text('plant:\n  ros__parameters: {seed: 1}\n'
                 '/**:\n  ros__parameters: {seed: 2, sensors: false}\n'
                 '/plant:\n  ros__parameters: {seed: 3}\n')
    assert pfile.read_params_file(f, 'plant') == {'seed': 3, 'sensors': False}
    # zoh_ms in the wildcard entry is the controller's: the plant ignores it, as ROS does
    f.write_text('/**:\n  ros__parameters: {cylinder: lfc, zoh_ms: 5}\n'
                 '/ns/plant:\n  ros__parameters: {mass_kg: 3.24}\n')
    assert pfile.check_params_file(f, ['plant'])['plant'] == {'cylinder': 'lfc', 'mass_kg': 3.24}
    f.write_text('plant:\n  ros__parameters: {mass: 3.24}\n')
    with pytest.raises(gparams.ParamError, match="node plant has no parameter 'mass'"):
        pfile.check_params_file(f, ['plant'])
    f.write_text('plant:\n  ros__parameters: {mass_kg: -3.0}\n')
    with pytest.raises(gparams.ParamError, match=r'node plant: mass_kg = -3.0 is out of range'):
        pfile.check_params_file(f, ['plant'])
    f.write_text('controller: {zoh_ms: 5}\n')
    with pytest.raises(gparams.ParamError, match='ros__parameters'):
        pfile.read_params_file(f, 'controller')


def test_nodes_disagreeing_on_the_cylinder_are_refused():
    with pytest.raises(gparams.ParamError, match='disagree on the cylinder'):
        pfile.run_config_from_params({'plant': {'cylinder': 'hfc'},
                                     'controller': {'cylinder': 'lfc'}})


# ------------------------------------------------------------------------------------------
# the controller swap
# ------------------------------------------------------------------------------------------

def _make(cfg):
    name, hold, *overrides = cfg     # (name, hold_ms[, gain overrides])
    return make_controller(name, HFC, hold_ms=hold, overrides=overrides[0] if overrides else None)


def _moving_samples(n):
    """Return an open-loop record: the piston moves at 0.1 m/s (so estimates are non-zero)."""
    return [Sample(k * 1e-3, 0.3 + 0.1 * k * 1e-3, 4e5, 3e5, 6e5) for k in range(n)]


def _core_after(samples, ref, warmup, first=('smc3', 0)):
    """Return a core that ran `first` on `samples` (warm-up `warmup`), and its last command."""
    core = ControllerCore(first, _make, warmup=lambda cfg: warmup)
    last = None
    for s in samples:
        last = core.step(s, ref)
    return core, last


def test_swap_happens_at_the_next_sample_and_is_warmed_up():
    samples = _moving_samples(400)
    ref = Reference(0.0, 0.35)
    core, _ = _core_after(samples[:200], ref, 100)
    core.request(('smc7', 0))
    assert core.pending == ('smc7', 0) and core.controller.name == 'smc3'
    core.step(samples[200], ref)
    assert core.controller.name == 'smc7' and core.pending is None
    assert core.switches[-1].t == samples[200].t and core.switches[-1].warmup_samples == 100
    # the estimator carried over: the same estimate as an smc7 that ran all along
    ref_ctrl = make_controller('smc7', HFC)
    for s in samples[:201]:
        ref_ctrl.step(s, ref)
    got, want = core.internals(), ref_ctrl.internals()
    assert got['v_est'] == pytest.approx(0.1, rel=1e-6)
    assert got['v_est'] == pytest.approx(want['v_est'], rel=1e-9)
    assert got['a_est'] == pytest.approx(want['a_est'], abs=1e-6)
    assert got['s'] == pytest.approx(want['s'], rel=1e-9)


def test_the_warm_up_history_gives_the_garbage_collector_nothing_to_traverse():
    import gc
    samples = _moving_samples(3000)
    ref = Reference(0.0, 0.35)
    core, _ = _core_after(samples[:1000], ref, 100)
    gc.collect()
    before = len(gc.get_objects())
    for s in samples[1000:]:          # 2 000 more samples kept
        core.step(s, ref)
    gc.collect()
    # Sample and Reference objects would be 4 000 more tracked objects (each full collection
    # of a real-time process traverses them); flat tuples of floats are untracked
    assert len(gc.get_objects()) - before < 100


def test_swap_without_warmup_starts_at_rest():
    samples = _moving_samples(300)
    ref = Reference(0.0, 0.35)
    core, _ = _core_after(samples[:200], ref, 0)
    core.request(('smc7', 0))
    core.step(samples[200], ref)
    assert core.internals()['v_est'] == 0.0   # the first sample of a fresh estimator


def test_last_request_before_the_boundary_wins_and_hold_phase_restarts():
    samples = _moving_samples(50)
    ref = Reference(0.0, 0.35)
    core, _ = _core_after(samples[:12], ref, 10, first=('smc3', 5))
    core.request(('smc7', 0))
    core.request(('smci3', 10))
    core.step(samples[12], ref)
    assert core.controller.name == 'smci3'
    assert [sw.new for sw in core.switches] == [('smci3', 10)]
    held = [core.internals()['held']]
    for s in samples[13:23]:
        core.step(s, ref)
        held.append(core.internals()['held'])
    # computes at the boundary, holds 9 samples, computes again 10 samples later
    assert held == [0.0] + [1.0] * 9 + [0.0]


def test_a_dvmpc_solving_ahead_takes_over_with_the_command_applied_and_its_valve_states():
    samples = _moving_samples(300)
    ref = Reference(0.0, 0.45)     # 130 mm ahead of the piston: SMC3 pushes
    core, last = _core_after(samples[:200], ref, 100)
    assert last == (True, False, False, True)
    core.request(('dvmpc', 5, {'solve_ahead': True}))
    assert core.step(samples[200], ref) == last     # bumpless: the push held, not re-solved
    inner = core.controller.inner
    # the valve states replayed under the 100 pushes it observed: A's inlet and B's outlet
    # open (state 1 after 4 ms of opening delay), the others closed
    assert inner._valves == [1.0, 0.0, 0.0, 1.0]
    assert inner.ahead_solves == 0 and inner.late_solves == 0 and inner._jobs[-1][1].done
    # without a warm-up too: the command still applied is held
    cold, _ = _core_after(samples[:200], ref, 0)
    cold.request(('dvmpc', 5, {'solve_ahead': True}))
    assert cold.step(samples[200], ref) == last


def test_a_request_that_cannot_be_built_raises_and_leaves_nothing_pending():
    core = ControllerCore(('smc3', 0), _make, warmup=lambda cfg: 10)
    with pytest.raises(ValueError):
        core.request(('smc3', -5))
    assert core.pending is None


# ------------------------------------------------------------------------------------------
# the distributed graph's helpers
# ------------------------------------------------------------------------------------------

def test_start_gate_waits_for_the_graph_then_the_delay():
    gate = StartGate(subscribers=3, delay=0.5)
    assert not gate.update(2, 1, now=0.0)
    assert not gate.update(3, 0, now=0.1)
    assert not gate.update(3, 1, now=0.2)
    assert not gate.update(2, 1, now=0.6)     # dropped: the delay restarts
    assert not gate.update(3, 1, now=0.7)
    assert not gate.update(3, 1, now=1.19)
    assert gate.update(3, 1, now=1.2)
    assert gate.update(0, 0, now=1.3)         # once open, stays open


def test_stamp_matcher_pairs_by_stamp_and_drops_what_can_no_longer_pair():
    m = StampMatcher(('sample', 'ref'), capacity=3)
    assert m.put('sample', 1, 's1') is None
    assert m.put('sample', 2, 's2') is None
    assert m.put('ref', 2, 'r2') == ('s2', 'r2')
    assert m.dropped == 1            # stamp 1 can no longer pair
    assert m.put('ref', 1, 'r1') is None and m.late == 1
    for k in (3, 4, 5, 6):
        m.put('sample', k, k)
    assert m.dropped == 2            # capacity 3: the oldest went
    assert m.put('ref', 3, 'r3') is None
    assert m.put('ref', 6, 'r6') == (6, 'r6')


def test_rig_params_file_loads_for_every_rig_node():
    values = pfile.check_params_file(config_path('rig_params'), pfile.RIG_NODES)
    builders = {'daq': npar.build_daq_config, 'trajectory': npar.build_trajectory_config,
                'metrics': npar.build_metrics_config}
    for node, specs in pfile.RIG_NODES.items():
        builder = builders.get(node) or npar.controller_builder(specs())
        assert gparams.ParamSet(specs(), builder, values[node]).config is not None
    from pneumatic_servo.hardware.config import load_rig
    assert values['controller']['cylinder'] == load_rig(values['daq']['rig']).cylinder.name
    # a rig's DVMPC solves a hold ahead, beside the loop; the offline default does not
    rig = gparams.ParamSet(npar.controller_specs(),
                           npar.controller_builder(npar.controller_specs()),
                           {**values['controller'], 'controller': 'dvmpc'}).config
    assert rig.overrides() == {'solve_ahead': True}
    assert controller_params({'controller': 'dvmpc'}).config.overrides() == {}
