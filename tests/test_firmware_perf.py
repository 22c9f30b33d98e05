"""Cost of one tick: hc_step() instructions (valgrind callgrind, host build) and the Cortex-M4F
image's flash and RAM (arm-none-eabi-size).  Budget: under 2000 instructions a tick, 32 KB flash, 24 KB RAM."""
import shutil

import pytest

from testsupport import fw_fixtures as fx
from generator.codegen import render as fw


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed (apt-get install valgrind)")
def test_hc_step_instruction_count(tmp_path):
    model = fx.make_model()
    full = fw.callgrind_instructions(model, tmp_path / "all", plugins=True)
    fb = fw.callgrind_instructions(model, tmp_path / "fb", plugins=False)
    print(f"\nhc_step: {full:.0f} instructions with both plug-ins, {fb:.0f} feedback only")
    assert fb < full < 2000
    again = fw.callgrind_instructions(model, tmp_path / "again", plugins=True)
    assert again == full                                   # callgrind counts repeat exactly


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                    reason="arm-none-eabi-gcc not installed (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)")
def test_cortex_m4f_size(tmp_path):
    size = fw.arm_size(fx.make_model(), tmp_path)
    print(f"\ncortex-m4f image: flash {size['flash']} B, RAM {size['ram']} B")
    # RAM: 24 KB of the Cortex-M4F target's 128 KB (render.TARGETS ram_kb): the speed-aware
    # correction's memories m1 and m2 (render.DEFAULT_CONFIG rc_speed, rc_speed_quad) take 4 HC_RC_SIZE
    # reals (this model: 12932 B without them, 17564 B with them)
    assert size["flash"] < 32 * 1024 and size["ram"] < 24 * 1024
