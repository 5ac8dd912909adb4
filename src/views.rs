//! What the recordings show of a scenario beyond its ticks: the desired path, the sensor views
//! and the vehicle's rotors, for a run's recording and for the files rebuilt from its MCAP.

use orchestrator::scenario::Scenario;

/// The desired path, sampled at 20 Hz, for the 3D view.
pub fn reference_path(s: &Scenario) -> Vec<[f64; 3]> {
    let samples = (s.duration_s * 20.0).ceil() as u64;
    (0..=samples).map(|i| s.reference.sample(i as f64 / 20.0).pos_m).collect()
}

/// The sensor views of a run with sensors or a full-state estimate (the `.rrd`'s Sensors tab).
pub fn sensor_view(s: &Scenario) -> Option<recording::SensorView> {
    (s.sensors != Default::default() || s.estimator.kind == estimator::EstimatorKind::Ekf)
        .then_some(recording::SensorView { gravity_mps2: s.plant.gravity_mps2 })
}

/// The rotor views of a vehicle with rotors (the `.rrd`'s spinning blades and Vehicle tab).
pub fn vehicle_view(s: &Scenario) -> Option<recording::VehicleView> {
    let rotors = plant::rotors::Rotors::new(s.plant.rotors.as_ref()?).ok()?;
    Some(recording::VehicleView {
        positions_m: rotors.positions().to_vec(),
        directions: rotors.directions().to_vec(),
        speed_max_rad_s: rotors.params().speed_max_rad_s,
        // The `.rrd` adds the tab once the commands say a flight controller reports its state.
        flight_controller: false,
    })
}
