//! The harness's plant: frame k published at k · dt, each setpoint applied as it arrives (older
//! than the ESC timeout: refused), the physics stepped at (k + 1) · dt.

use super::*;

impl Harness<'_> {
    /// The plant: steps the tick that ends now (after the first) and publishes the next frame.
    pub(super) fn tick(&mut self) -> bool {
        if self.plant_seq > 0 {
            // A frame is out: the tick it opened ends now.
            let physics_dt = self.dt_us as f64 / 1e6 / self.substeps as f64;
            for _ in 0..self.substeps {
                self.plant.step(physics_dt);
            }
            self.k += 1;
            self.rec.ticks = self.k;
            let truth = self.plant.truth();
            let e = truth.euler_rad;
            let tilt = e.x.abs().max(e.y.abs()).to_degrees();
            self.rec.max_tilt_deg = self.rec.max_tilt_deg.max(tilt);
            let z_ref = self.cfg.scenario.profile.at(self.k as f64 * self.dt_us as f64 / 1e6)[0].value;
            self.rec.max_height_error_m = self.rec.max_height_error_m.max((truth.point_m(&self.reference_point).z - z_ref).abs());
            if let Some((t, why)) = truth.crash {
                self.rec.crash = Some(format!("t = {t:.3} s: {why}"));
                return false;
            }
            if self.k >= self.total_ticks {
                return false;
            }
        }
        self.plant_seq += 1;
        let t_k = self.k as f64 * self.dt_us as f64 / 1e6;
        plant_sim::sensing::fill_frame(&mut self.plant, &mut self.frame, Header::new(self.hash, 0, self.plant_seq), self.k, t_k, false);
        let frame = Rc::new(self.frame);
        for id in self.ids.clone() {
            if self.nodes[&id].core.is_some() {
                let at = self.now_us + self.jitter(5, 50);
                self.push(at, Ev::Frame(id, frame.clone()));
            }
        }
        let next = self.t0_us + (self.k + 1) * self.dt_us;
        self.push(next, Ev::Tick);
        true
    }

    pub(super) fn apply(&mut self, sp: &MotorSetpoint) {
        if sp.check(self.hash).is_err() || sp.hold == Hold::Ack as u8 {
            return;
        }
        if plant_sim::sensing::too_old(self.k, sp.tick, self.esc_timeout_ticks) {
            self.rec.stale_setpoints_refused += 1;
            return;
        }
        let t_k = self.k as f64 * self.dt_us as f64 / 1e6;
        if self.plant.set_motor(sp.id, t_k, sp.u) {
            let line = self.rec.applied.len() + 2;
            self.rec.applied.push(AppliedRow { line, ..AppliedRow::of(sp, self.k, t_k) });
        }
    }
}
