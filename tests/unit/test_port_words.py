"""The port check's words and its reading of /proc/net tables
(swarm_sitl/port_check.py), pure: the tables are text given here."""

from __future__ import annotations

from swarm_sitl.port_check import role_label, short_command, socket_inodes

UDP = """\
   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref pointer drops
  421: 0100007F:38D6 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 55501 2 0000000000000000 0
  600: 00000000:38D6 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 55502 2 0000000000000000 0
  601: 0100007F:38D7 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 55503 2 0000000000000000 0
  602: 0100007F:38D6 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 0 2 0000000000000000 0
"""
TCP = """\
  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode
   0: 0100007F:1D17 00000000:0000 0A 00000000:00000000 00:00000000 00000000     0        0 777 1 0000000000000000 100 0 0 10 0
   1: 0100007F:1D17 0100007F:D2F0 01 00000000:00000000 00:00000000 00000000     0        0 778 1 0000000000000000 20 4 30 10 -1
   2: garbage
"""


def test_the_sockets_on_a_port_are_found_by_inode() -> None:
    assert socket_inodes(UDP, 0x38D6, tcp=False) == {55501, 55502}  # inode 0: no owner
    assert socket_inodes(UDP, 14550, tcp=False) == {55501, 55502}
    assert socket_inodes(UDP, 1, tcp=False) == set()
    # TCP: the listener only, not a connection that happens to use the port
    assert socket_inodes(TCP, 7447, tcp=True) == {777}


def test_roles_and_commands_in_words() -> None:
    assert role_label("gcs") == "ground-station MAVLink"
    assert role_label("zenoh") == "zenoh router"
    assert role_label("vehicle 3 api local") == "vehicle 3 API link"
    assert role_label("vehicle 12 gcs local") == "vehicle 12 ground-station link"
    argv = ["/work/venv/bin/python", "-P", "-m", "swarm_sitl.cli", "gcs", "x.toml"]
    assert short_command(argv) == "swarm-sitl gcs x.toml"
    assert short_command(["/usr/bin/nc", "-lu", "14550"]) == "nc -lu 14550"
    long = short_command(["prog", *["word"] * 100])
    assert len(long) == 100 and long.endswith("...")
