# The demo's drive script: (duration s, linear m/s, angular rad/s), played on simulation time.
steps:
  - {label: settle, duration: 1.0, linear: 0.0, angular: 0.0}
  - {label: forward, duration: 5.0, linear: 1.0, angular: 0.0}
  - {label: turn left, duration: 5.0, linear: 0.5, angular: 0.5}
  - {label: stop, duration: 3.0, linear: 0.0, angular: 0.0}
  - {label: spin at 180 deg/s, duration: 5.0, linear: 0.0, angular: 3.141592653589793}
  - {label: stop, duration: 4.0, linear: 0.0, angular: 0.0}
