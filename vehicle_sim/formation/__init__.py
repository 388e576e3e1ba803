"""The distributed formation law (`law`): consensus toward the virtual leader
plus bounded repulsion from neighbours and obstacles, the APF baseline, and the
communication graph (`topology`). Pure; imports only the flight core."""
