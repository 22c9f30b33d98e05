"""What several test modules share and that is no test itself: the hand-made firmware suite and its
Python mirrors (fw_fixtures), the emulated board on a pty (board), the supervisor Pilot helpers
(sv_pilot), corrupted-link frames (frames), the host-firmware fault harness (safety) and the
scale ramp on the emulator (ramp).  A test module imports these, never another test module."""
