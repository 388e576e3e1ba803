"""The autopilot of one vehicle, pure: flight modes (`modes`), the MAVLink
command decoder (`commands`), the parameter table and server (`parameters`,
`param_server`), telemetry builders (`telemetry`), STATUSTEXT events
(`events`) and failsafes (`failsafe`). Messages in, messages and states out;
time is an argument; no socket."""
