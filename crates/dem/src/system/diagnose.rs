//! What a non-finite state is blamed on: the coupling inputs first, then the state.

use super::*;

impl DemSystem {
    pub(super) fn non_finite_error(&self, i: usize, time: Real) -> DemError {
        let p = &self.particles;
        // Coupling inputs first: they are the usual root cause.
        let inputs: [(&'static str, Real); 9] = [
            ("force_x", p.force_x[i]),
            ("force_y", p.force_y[i]),
            ("force_z", p.force_z[i]),
            ("torque_x", p.torque_x[i]),
            ("torque_y", p.torque_y[i]),
            ("torque_z", p.torque_z[i]),
            ("drag_u", p.drag_u[i]),
            ("drag_v", p.drag_v[i]),
            ("drag_w", p.drag_w[i]),
        ];
        if let Some(&(field, value)) = inputs.iter().find(|(_, v)| !v.is_finite()) {
            return DemError::InvalidParticle {
                index: i,
                id: p.id[i],
                field,
                value,
                allowed: "finite",
            };
        }
        let fields: [(&'static str, Real); 9] = [
            ("u", p.u[i]),
            ("v", p.v[i]),
            ("w", p.w[i]),
            ("omega_x", p.omega_x[i]),
            ("omega_y", p.omega_y[i]),
            ("omega_z", p.omega_z[i]),
            ("x", p.x[i]),
            ("y", p.y[i]),
            ("z", p.z[i]),
        ];
        if p.drag_coeff[i] < 0.0 || !p.drag_coeff[i].is_finite() {
            return DemError::InvalidParticle {
                index: i,
                id: p.id[i],
                field: "drag_coeff",
                value: p.drag_coeff[i],
                allowed: "finite and >= 0 kg/s",
            };
        }
        if p.added_mass[i] < 0.0 || !p.added_mass[i].is_finite() {
            return DemError::InvalidParticle {
                index: i,
                id: p.id[i],
                field: "added_mass",
                value: p.added_mass[i],
                allowed: "finite and >= 0 kg",
            };
        }
        let (field, value) = fields
            .iter()
            .copied()
            .find(|(_, v)| !v.is_finite())
            .unwrap_or(("|u|", p.velocity(i).norm()));
        DemError::NonFiniteState {
            index: i,
            id: p.id[i],
            field,
            value,
            time,
        }
    }
}
