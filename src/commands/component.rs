//! `component <role>`: one built-in component as a process (what `run` starts).

use std::process::ExitCode;

use anyhow::{Result, bail};
use lockstep::Role;

/// Serves `role` on the bus named by the environment, until the run's STOP.
pub fn serve(role: &str, differentiator: Option<&str>, lipschitz: Option<f64>) -> Result<ExitCode> {
    use lockstep::{ControllerRole, EstimatorRole, PlantRole, Runtime, role};
    let Some(role) = Role::from_name(role) else {
        bail!("unknown role `{role}`: expected plant, estimator or controller");
    };
    let mut params = lockstep::Params::from_env()?;
    match differentiator {
        None => {}
        Some("smf") => {
            params.table_mut().remove("differentiator");
        }
        Some("levant") => {
            let mut p = differentiator::LevantParams::default();
            if let Some(l) = lipschitz {
                p.lipschitz = l;
            }
            let value = toml::Value::try_from(differentiator::DifferentiatorConfig::Levant(p))?;
            params.table_mut().insert("differentiator".into(), value);
        }
        Some(other) => bail!("unknown differentiator `{other}`: expected smf or levant"),
    }
    match role {
        Role::Plant => {
            let mut plant = plant::Plant::from_params(&params)?;
            lockstep::roles::serve_plant(&Runtime::<role::Plant>::from_env()?, &mut plant)?;
        }
        Role::Estimator => {
            let mut estimator = estimator::OutputEstimator::from_params(&params)?;
            lockstep::roles::serve_estimator(&Runtime::<role::Estimator>::from_env()?, &mut estimator)?;
        }
        Role::Controller => {
            let mut controller = controller::FlightController::from_params(&params)?;
            lockstep::roles::serve_controller(&Runtime::<role::Controller>::from_env()?, &mut controller)?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
