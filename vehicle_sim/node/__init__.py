"""The vehicle process: the shell around the pure core (`process`), its two
clocks (`clocks`), its MAVLink UDP links (`mav_link`) and its zenoh side
(`fleet_link`). The only part of vehicle_sim that does I/O."""
