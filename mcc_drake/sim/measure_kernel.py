"""MujocoRobot's whole read-out after mj_forward in one compiled call (`Readout.measure`).

It chains the kernels that have their own specifications and tests: the contact snapshot
(`readout_kernels.contact_arrays`), the joint / IMU / base read-out
(`readout_kernels.robot_readout`), the ground-truth wrenches (`mujoco_robot_index.
link_wrenches`, with the feet's F/T frames read as `RobotIndex.foot_frames` does), every
sheet's cell forces (`tactile_sim_kernels.all_sheet_forces`) and raw intensities
(`sensor_kernels.raw_all_kernel`). One call instead of ~60 numpy / binding calls per period:
after five physics steps each of those runs cold (~3-5 us), more than its arithmetic.
"""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
from numba import njit

from mcc_drake.sim.mujoco_robot_index import RobotIndex, link_wrenches
from mcc_drake.sim.mujoco_tactile import ContactSnapshot, MujocoTactile
from mcc_drake.sim.readout_kernels import contact_arrays, robot_readout
from mcc_drake.sim.sensor_kernels import raw_all_kernel
from mcc_drake.sim.tactile_sim_kernels import all_sheet_forces


@njit(cache=True, error_model="numpy")
def measure_kernel(geom, pos, frame, efc_address, dim, friction, efc_force, geom_bodyid,
                   pyramidal, qpos, qvel, qpos_adr, dof_adr, base_q0, base_v0, base_body,
                   xpos, xmat, subtree_com, quat, sensordata, gyro0, accel0, imu_sum, samples,
                   gyro_bias, z, stds, offsets, robot, rigid_link, offset_L, foot_links,
                   foot_site, foot_id, site_xpos, site_xmat, foot0, links, starts, p_L, n_L,
                   geom_type, geom_xpos, geom_xmat, geom_size, sheet_cfg, affine, status,
                   cell_gain, cell_bias, cal, noise_std, z_cells, draw_cells, quantization,
                   raw_max, dead, stuck, stuck_value, nan_cells, tactile0, out):
    """Every numeric output into out; returns the snapshot arrays (geom1, geom2, body1, body2,
    p_W, F_2_W), the link wrenches W (nbody,6), the links touching the environment (the
    nonzero counts), the cell forces (N,) and the number of sheets left to numpy.
    sheet_cfg: (ray_start_depth, skin_thickness, coverage_margin); cal: (offset, gain,
    saturation_force); foot0 / tactile0: the offsets of foot_wrenches / the tactile rows in
    out; z holds the joint and IMU draws (70) then the noisy cells' draws, in draw_cells
    order. A sheet whose status is set to NUMPY needs mujoco_tactile.sheet_forces (its raw
    intensities are then redone by the caller)."""
    g1, g2, b1, b2, p_c, F = contact_arrays(geom, pos, frame, efc_address, dim, friction,
                                            efc_force, geom_bodyid, pyramidal)
    robot_readout(qpos, qvel, qpos_adr, dof_adr, base_q0, base_v0, xmat[base_body],
                  subtree_com[base_body], quat, sensordata, gyro0, accel0, imu_sum, samples,
                  gyro_bias, z, stds, offsets, out)
    p_WF, R_WF = np.empty((2, 3)), np.empty((2, 9))
    for side in range(2):
        i = foot_id[side]
        for r in range(3):
            p_WF[side, r] = site_xpos[i, r] if foot_site[side] else xpos[i, r]
        for r in range(9):
            R_WF[side, r] = site_xmat[i, r] if foot_site[side] else xmat[i, r]
    W, count, foot = link_wrenches(b1, b2, F, p_c, robot, rigid_link, xpos, xmat, offset_L,
                                   foot_links, p_WF, R_WF)
    for j in range(12):
        out[foot0 + j] = foot[j]
    n = p_L.shape[0]
    forces = np.empty(n)
    all_sheet_forces(links, starts, p_L, n_L, xpos, xmat, b1, b2, g1, g2, p_c, F, robot,
                     geom_type, geom_xpos, geom_xmat, geom_size, sheet_cfg[0], sheet_cfg[1],
                     sheet_cfg[2], affine, forces, status)
    for j in range(draw_cells.shape[0]):
        z_cells[draw_cells[j]] = z[70 + j]
    raw_all_kernel(forces, cell_gain, cell_bias, cal[0], cal[1], cal[2], noise_std, z_cells,
                   quantization, raw_max, dead, stuck, stuck_value, nan_cells,
                   out[tactile0:tactile0 + n])
    return g1, g2, b1, b2, p_c, F, W, np.flatnonzero(count), forces, status.sum()


class Readout:
    """The constants of `measure_kernel` for one MujocoRobot (its index, tactile sheets,
    sensor noise, output layout and views of its scratch MjData / MjModel arrays)."""

    def __init__(self, model, index: RobotIndex, tactile: MujocoTactile, views: SimpleNamespace,
                 stds: np.ndarray, offsets: np.ndarray, foot0: int, tactile0: int,
                 gyro_bias: np.ndarray):
        self.model, self.index, self.tactile, self.views = model, index, tactile, views
        self.pyramidal = model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
        self.quat = np.empty(4)
        self.no_imu_sum = np.zeros(6)
        site = mujoco.mjtObj.mjOBJ_SITE
        self.foot_site = np.array([obj == site for obj, _ in index._foot_frames])
        self.foot_id = np.array([i for _, i in index._foot_frames], dtype=np.int64)
        t, s, cfg = tactile, tactile.all_sensors, tactile.config
        self.sheet_cfg = np.array([cfg.ray_start_depth, cfg.skin_thickness, cfg.coverage_margin])
        self.cal = np.array(s._scalars, dtype=float)
        c = s._per_cell
        self.z_cells = np.zeros(s.num_cells)
        self._const_index = (index.qpos_adr, index.dof_adr, index.base_q0, index.base_v0,
                             index.base_body)
        self._const_sheets = (t._links, t._starts, t._p_L, t._n_L)
        self._const_sensors = (s._gain, s._bias, self.cal, c["noise_std"], self.z_cells,
                               s.draw_cells, c["quantization"], c["raw_max"], s._dead,
                               s._stuck, c["stuck"], s._nan)
        self._stds, self._offsets, self._gyro_bias = stds, offsets, gyro_bias
        self._foot0, self._tactile0 = foot0, tactile0
        self._warm_up(model)

    def _warm_up(self, model) -> None:
        """Compile (or load from numba's cache) measure_kernel for both layouts of
        MjData.contact's fields (strided views; C contiguous with one contact or none), so
        that no compile happens in a run (the robot emulator's real time)."""
        n_out = self._tactile0 + self.tactile.all_sensors.num_cells
        z = np.zeros(70 + self.tactile.all_sensors.num_draws)
        for k, step in ((1, 1), (2, 3)):  # world-world contacts: no robot link touches
            fields = SimpleNamespace(
                geom=np.zeros((k, 2 * step), np.int32)[:, ::step],
                pos=np.zeros((k, 3 * step))[:, ::step],
                frame=np.tile(np.eye(3).ravel(), (k, step))[:, ::step],
                efc_address=np.full(k * step, -1, np.int32)[::step],
                dim=np.full(k * step, 3, np.int32)[::step],
                friction=np.ones((k, 5 * step))[:, ::step])
            fake = SimpleNamespace(contact=fields, efc_force=np.zeros(4))
            self.measure(fake, z, None, 0, np.empty(max(n_out, self._foot0 + 12)))

    def measure(self, data, z: np.ndarray, imu_sum, imu_samples: int, out: np.ndarray):
        """Fill out at data's state (after mj_forward); returns (ContactSnapshot, link
        wrenches W, the links touching the environment, concatenated cell forces)."""
        v, idx, t = self.views, self.index, self.tactile
        c = data.contact
        mujoco.mju_mat2Quat(self.quat, v.site_xmat[idx.imu_site])
        qa, da, bq, bv, bb = self._const_index
        links, starts, p_L, n_L = self._const_sheets
        gain, bias, cal, noise_std, z_cells, draws, quant, raw_max, dead, stuck, stuck_value, \
            nan = self._const_sensors
        status = t._status
        g1, g2, b1, b2, p_c, F, W, touching, forces, numpy_sheets = measure_kernel(
            c.geom, c.pos, c.frame, c.efc_address, c.dim, c.friction, data.efc_force,
            v.geom_bodyid, self.pyramidal, v.qpos, v.qvel, qa, da, bq, bv, bb, v.xpos, v.xmat,
            v.subtree_com, self.quat, v.sensordata, idx.gyro_start, idx.accel_start,
            self.no_imu_sum if imu_sum is None else imu_sum, imu_samples, self._gyro_bias, z,
            self._stds, self._offsets, idx.robot_bodies, idx.rigid_link, idx.contact_offset_L,
            idx.foot_links, self.foot_site, self.foot_id, v.site_xpos, v.site_xmat,
            self._foot0, links, starts, p_L, n_L, v.geom_type, v.geom_xpos, v.geom_xmat,
            v.geom_size, self.sheet_cfg, t._affine, status, gain, bias, cal, noise_std,
            z_cells, draws, quant, raw_max, dead, stuck, stuck_value, nan, self._tactile0, out)
        snapshot = ContactSnapshot(geom1=g1, geom2=g2, body1=b1, body2=b2, p_W=p_c, F_2_W=F)
        if numpy_sheets:  # sheets on geoms the kernel does not cast: the numpy path
            for s in np.flatnonzero(status):
                name, link_id, sp_L, sn_L = t._sheets[s]
                forces[t.rows[name]] = t._numpy_sheet(self.model, data, snapshot, link_id,
                                                      sp_L, sn_L)
            rows = slice(self._tactile0, self._tactile0 + len(forces))
            t.raw_into(forces, z[70:], out[rows])
        return snapshot, W, touching, forces
