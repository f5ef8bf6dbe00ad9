#!/usr/bin/env bash
# Builds the mdlg C ABI as a static library and runs the C tests against it:
#   tests/c/run.sh host   gcc -std=c99 -Wall -Wextra -Werror -pedantic, on this machine
#   tests/c/run.sh m4f    arm-none-eabi-gcc for a Cortex-M4F, run under QEMU (mps2-an386)
# Each prints `checksum 0x... samples N` (checked against the host Rust
# playback by .ci/run) and `N passed, N failed`; exit status 1 on a failure.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
out="$root/target/mdlg-ffi-c"
mkdir -p "$out"
# The recorded frames as C strings (the M4F image has no file system):
# the plain recording and the secured one.
python3 - "$root/assets/frames" "$out/pvt5_log.h" <<'PY'
import sys
with open(sys.argv[2], "w") as f:
    f.write("/* Generated from assets/frames/pvt5*.log by tests/c/run.sh. */\n")
    for name, file in (("PVT5", "pvt5.log"), ("PVT5_SECURED", "pvt5-secured.log")):
        lines = [l for l in open(sys.argv[1] + "/" + file).read().splitlines() if l.strip()]
        f.write("static const char *const %s_LOG[] = {\n" % name)
        for line in lines:
            f.write('    "%s",\n' % line)
        f.write("};\n")
        f.write("#define %s_LINES %d\n" % (name, len(lines)))
PY
cflags=(-std=c99 -Wall -Wextra -Werror -pedantic -O2 -I "$root/crates/mdlg-ffi/include" -I "$out")
case "${1:-host}" in
host)
  (cd "$root" && cargo rustc -q -p mdlg-ffi --release --features panic-handler --crate-type staticlib -- -C panic=abort)
  gcc "${cflags[@]}" "$here/test_mdlg.c" "$root/target/release/libmdlg_ffi.a" -lm -o "$out/test_host"
  "$out/test_host"
  ;;
m4f)
  target=thumbv7em-none-eabihf
  (cd "$root" && cargo rustc -q -p mdlg-ffi --release --target $target --features panic-handler --crate-type staticlib)
  mcu=(-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16)
  arm-none-eabi-gcc "${cflags[@]}" "${mcu[@]}" -DMDLG_COUNT_INSTRUCTIONS -ffunction-sections -fdata-sections \
    -T "$here/m4f/link.ld" -nostartfiles --specs=nano.specs --specs=rdimon.specs \
    "$here/m4f/startup.c" "$here/test_mdlg.c" "$root/target/$target/release/libmdlg_ffi.a" \
    -Wl,--gc-sections -Wl,-Map="$out/test_m4f.map" -lm -o "$out/test_m4f.elf"
  arm-none-eabi-size "$out/test_m4f.elf"
  # -icount shift=0: virtual time advances 1 ns per instruction, so the
  # 25 MHz timer the test reads advances once per 40 instructions.
  timeout 900 qemu-system-arm -M mps2-an386 -nographic -semihosting -icount shift=0 \
    -kernel "$out/test_m4f.elf"
  ;;
*) echo "usage: $0 host|m4f" >&2; exit 2 ;;
esac
