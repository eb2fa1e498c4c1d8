//! # shearcell-diagnostics
//!
//! Observers that subscribe to step events and accumulate cumulative time and
//! space averages with block-averaged standard errors:
//!
//! | name | observer | results |
//! |---|---|---|
//! | `stress` | [`stress`] | `stress`, `stress_kinetic`, `stress_collisional` tensors; `p_ij_reduced`, `pressure_reduced`, `n1_over_p`, `n2_over_p`, `friction_ratio`; with spins `p_yx_reduced`, `antisymmetric_stress_reduced`; `error_vs_time` |
//! | `velocity` | [`velocity`] | `velocity_sq_{x,y,z}`, `rms_velocity`, `velocity_ratio`, `temperature_reduced`; with spins `mean_spin_{x,y,z}`, `spin_sq`, `mean_spin_z_reduced` |
//! | `energy_balance` | [`balance`] | `energy_balance_residual` (shear work against dissipation plus energy change, every step), `shear_work`, `energy_dissipated`, `energy_change` |
//! | `thermo` | [`thermo`] | a LAMMPS-like log on stdout, and `thermo.csv` |
//! | `lammps_dump`, `extxyz` | [`dump`] | trajectories with the sheared cell as a tilted cell |
//! | `energy` | [`energy`] | `kinetic_energy_density`, `potential_energy_density`, `total_energy_per_particle`, `collision_rate`, `shear_work_rate`, `dissipation_rate`, `energy_budget_closure`; with spins `rotational_energy_density` |

//!
//! [`theory`] gives the kinetic-theory predictions (Lun et al. 1984) they are
//! compared with.

pub mod balance;
pub mod blocking;
pub mod dump;
pub mod energy;
pub mod record;
pub mod stream;
pub mod stress;
pub mod theory;
pub mod thermo;
pub mod velocity;
