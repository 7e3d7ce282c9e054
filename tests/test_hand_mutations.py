"""Tests that the plausible bugs of issue 14 are each caught by the unit tests.

The plausible bugs of issue 14 (ten that once passed every test, ten more the weak tests
it lists would have missed): each is put into a scratch copy of uam_core and the unit
tests named for it must fail there.

Each mutation is a text replacement that must match the source exactly once, so a change
of the code shows here as a failure to apply (update the mutation, do not drop it).
"""

import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

from conftest import ROOT

CORE = 'src/uam_core/uam_core'
EC = 'tests/test_equations_control.py::'
EP = 'tests/test_equations_plant.py::'
EK = 'tests/test_equations_kinematics.py::'
HL = EC + 'test_helix_'
QC = EC + 'test_quad_controller_is_eqs_22_to_33_over_several_ticks'

# name: (file under uam_core, original text, mutated text, tests that must catch it)
MUTATIONS = {
    'eq22 with -psi': (
        'control/quad.py', 'sp, cp = math.sin(psi), math.cos(psi)',
        'sp, cp = math.sin(-psi), math.cos(-psi)',
        [EC + 'test_eq22_attitude_reference_turns_with_the_yaw', QC]),
    'eq31 gyroscopic sign': (
        'control/quad.py', 'U2 -= (Iyy - Izz) * dtheta * dpsi',
        'U2 += (Iyy - Izz) * dtheta * dpsi',
        [QC]),
    'eq39 K2 with 1/|sigma|': (
        'control/super_twisting.py', 'h * g.alpha / (2.0 * math.sqrt(abs(sigma)))',
        'h * g.alpha / abs(sigma)',
        [EC + 'test_eq39_K2_grows_as_alpha_over_twice_the_root_of_sigma']),
    'eq16 gyroscopic sign in the paper plant': (
        'plant.py', 'U2 / Ixx + (Iyy - Izz) / Ixx * dtheta * dpsi',
        'U2 / Ixx - (Iyy - Izz) / Ixx * dtheta * dpsi',
        [EP + 'test_paper_plant_uav_equations']),
    'force from t = 0': (
        'disturbance.py', 'return self.force if t >= self.start else np.zeros(3)',
        'return self.force',
        [EP + 'test_uav_force_x_scenario_is_1_5_N_along_world_x_from_5_s',
         EP + 'test_the_schedule_applies_the_force_from_its_tick_on']),
    'helix y velocity sign': (
        'trajectory.py', 'kdot = np.array([-R * ss * ds, R * cs * ds,',
        'kdot = np.array([-R * ss * ds, -R * cs * ds,',
        [EC + 'test_helix_velocity_and_acceleration_match_its_position']),
    'attitude filter tau halved': (
        'control/quad.py', 'tau = params.attitude_reference_filter',
        'tau = 0.5 * params.attitude_reference_filter',
        [QC]),
    'odometry twist in the world frame': (
        'signals.py', 'odom = Odometry((x, y, z), quat_from_euler(phi, theta, psi), vb, wb)',
        'odom = Odometry((x, y, z), quat_from_euler(phi, theta, psi), (vx, vy, vz), wb)',
        [EK + 'test_odometry_twist_is_in_the_body_frame',
         'tests/test_kinematics.py::test_quaternion_and_state_encoding_round_trip']),
    "make_plant('paper') gives the multibody plant": (
        'plant.py', "{'multibody': MultibodyPlant, 'paper': PaperPlant}",
        "{'multibody': MultibodyPlant, 'paper': MultibodyPlant}",
        [EP + 'test_make_plant_paper_gives_the_paper_plant',
         'tests/test_plant.py::test_paper_plant_matches_multibody_plant']),
    'K1 adapting on |sigma|': (
        'control/super_twisting.py', 'h * g.alpha / (abs(self.sigma_dot) + g.epsilon)',
        'h * g.alpha / (abs(sigma) + g.epsilon)',
        ['tests/test_control.py::test_K1_adapts_on_sigma_dot_not_on_sigma',
         EC + 'test_eq38_K1_grows_as_alpha_over_sigma_dot_plus_epsilon']),
    # The issue counts twenty bugs and describes the ten above. The other ten: bugs that the
    # weak tests it lists, and the README's promises about the helix, the quaternion and the
    # metrics, would have let through.
    'filtered derivative ignores tau': (
        'control/filters.py', 'step = self._a * (x - self._z)', 'step = x - self._z',
        ['tests/test_control.py::test_filtered_derivative_returns_a_ramps_slope',
         EC + 'test_eq40_filtered_differentiator_on_a_ramp_is_a_first_order_lag']),
    'eq30 integral of sigma, not of its sign': (
        'control/super_twisting.py', 'self.v -= h * self.k2 * s', 'self.v -= h * self.k2 * sigma',
        [EC + 'test_eq30_super_twisting_with_fixed_gains_in_closed_form',
         'tests/test_control.py::'
         'test_fixed_gain_super_twisting_converges_in_finite_time_to_order_h2']),
    'quaternion of the XYZ order': (
        'signals.py', 'sf * ct * cp - cf * st * sp,', 'sf * ct * cp + cf * st * sp,',
        [EK + 'test_odometry_orientation_is_Rz_Ry_Rx_as_a_quaternion',
         'tests/test_kinematics.py::test_quaternion_and_state_encoding_round_trip']),
    'helix centred on the hover pose': (
        'trajectory.py', 'o[0] - R + R * cs', 'o[0] + R * cs',
        [HL + 'radius_period_climb_and_amplitudes',
         HL + 'ramp_starts_at_rest_from_the_hover_pose']),
    'helix period read as 1/omega': (
        'trajectory.py',  # the helix's (the lemniscate's omega reads the same)
        'self.radius = params.radius\n        self.omega = 2.0 * math.pi / params.period',
        'self.radius = params.radius\n        self.omega = 1.0 / params.period',
        [HL + 'radius_period_climb_and_amplitudes']),
    'helix climbs without the ramp': (
        'trajectory.py', 'o[2] + self.climb * g', 'o[2] + self.climb * t',
        [HL + 'velocity_and_acceleration_match_its_position',
         HL + 'ramp_starts_at_rest_from_the_hover_pose']),
    'helix phase of a linear ramp': (
        'trajectory.py', 'g = T * u ** 4 * (2.5 - 3.0 * u + u * u)', 'g = 0.5 * T * u * u',
        [HL + 'velocity_and_acceleration_match_its_position']),
    'RMSE without the root': (
        'metrics.py', 'math.sqrt(float(np.mean(x * x)))', 'float(np.mean(x * x))',
        [EC + 'test_rmse_and_variation_definitions']),
    'variation across the inputs, not over time': (
        'metrics.py', 'np.abs(np.diff(u, axis=0))', 'np.abs(np.diff(u, axis=1))',
        [EC + 'test_rmse_and_variation_definitions',
         EC + 'test_tracking_errors_and_summary']),
    'mixer yaw with the spin directions swapped': (
        'plant.py', '[-d, d, -d, d]])', '[d, -d, d, -d]])',
        [EP + 'test_mixer_wrench_from_rotor_positions_and_spin_directions']),
}


def _tree(tmp, name, mutation):
    """A scratch repository: uam_core mutated, the tests and config as they are."""
    file, old, new, _ = mutation
    root = tmp / name.replace(' ', '_').replace("'", '').replace('/', '_').replace('|', '')
    shutil.copytree(ROOT / CORE, root / CORE, ignore=shutil.ignore_patterns('__pycache__'))
    for part in ('tests', 'config'):
        shutil.copytree(ROOT / part, root / part, ignore=shutil.ignore_patterns('__pycache__'))
    (root / 'src' / 'uam_tools').symlink_to(ROOT / 'src' / 'uam_tools')
    path = root / CORE / file
    text = path.read_text()
    assert text.count(old) == 1, f'{name}: {old!r} is not once in {file}'
    path.write_text(text.replace(old, new))
    return root


def _run(root, tests):
    env = {k: v for k, v in os.environ.items() if k != 'PYTHONPATH'}
    env['PYTHONPATH'] = f'{root}/src/uam_core'  # the copy, never the original
    # The mutations are of the readable Python, so that is what runs (UAM_KERNELS=0): the
    # controllers' compiled kernels are their own code, checked against it bit for bit by
    # tests/test_kernels.py.
    env['UAM_KERNELS'] = '0'
    return subprocess.run([sys.executable, '-m', 'pytest', '-q', '-x', '-p', 'no:cacheprovider',
                           *tests], cwd=root, env=env, capture_output=True, text=True,
                          timeout=300)


def test_every_hand_mutation_is_caught(tmp_path):
    roots = {name: _tree(tmp_path, name, m) for name, m in MUTATIONS.items()}
    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = dict(zip(MUTATIONS, pool.map(lambda n: _run(roots[n], MUTATIONS[n][3]), MUTATIONS)))
    survived = [n for n, r in runs.items() if r.returncode != 1]
    assert not survived, {n: runs[n].stdout[-600:] + runs[n].stderr[-600:] for n in survived}
    # and the scratch copy is what ran: unmutated, the same tests pass there
    clean = tmp_path / 'clean'
    shutil.copytree(ROOT / CORE, clean / CORE, ignore=shutil.ignore_patterns('__pycache__'))
    for part in ('tests', 'config'):
        shutil.copytree(ROOT / part, clean / part, ignore=shutil.ignore_patterns('__pycache__'))
    (clean / 'src' / 'uam_tools').symlink_to(ROOT / 'src' / 'uam_tools')
    tests = sorted({t for m in MUTATIONS.values() for t in m[3]})
    r = _run(clean, tests)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]


@pytest.mark.parametrize('name', list(MUTATIONS))
def test_hand_mutation_still_applies(name):
    file, old, _, tests = MUTATIONS[name]
    assert (ROOT / CORE / file).read_text().count(old) == 1, name
    for t in tests:
        path, _, func = t.partition('::')
        assert f'def {func}(' in (ROOT / path).read_text(), t
