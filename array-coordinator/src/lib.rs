//! The coordinator core of an MRFA: what the elected origin module runs every control tick.
//!
//! From the model of the current array ([`mrfa_shared::model::ArrayModel`]) it computes the
//! virtual input [T_z, τ_x, τ_y, τ_z] with the fixed-time sliding-mode controller
//! ([`control`]), allocates it to the motors with minimum energy ([`alloc`]: the paper's
//! pseudo-inverse, or the bounded allocator with failed-actuator handling), and judges how
//! much authority is left ([`acai`]). With `[control.estimator]` it learns an unknown payload's
//! mass and moment online and flies with them ([`estimator`]). Everything here is a pure function of its inputs and the
//! injected time: no I/O, no clocks.
//!
//! ```
//! use array_coordinator::alloc::Allocator;
//! use mrfa_shared::array::ArrayConfig;
//! use mrfa_shared::model::ModelKind;
//! let array = ArrayConfig::from_str(include_str!("../../deploy/arrays/mrfa-1.toml"), "mrfa-1").unwrap();
//! let model = array.model(ModelKind::Origin);
//! let alloc = Allocator::healthy(&model).unwrap();
//! let hover = alloc.bounded(&model.hover_motor_wrench());
//! assert!(hover.u.iter().all(|u| approx::abs_diff_eq!(*u, 0.2882, epsilon = 1e-4)));
//! ```
#![warn(missing_docs)]

pub mod acai;
pub mod alloc;
pub mod control;
pub mod coordinator;
pub mod estimator;
pub mod health;
