"""SOEM (through pysoem) as an independent master of `pm-ethercat ring`.

Usage: pysoem_master.py INTERFACE CYCLES
Prints one JSON object: what config_init found, the SDO reads, the IO map
and DC results, the states reached and the working-counter errors over
CYCLES process-data cycles at 1 ms. The Rust test
(tests/pysoem.rs) checks it. SOEM is GPL: this script only runs it in
the test venv, nothing links it.
"""

import json
import sys
import time

import pysoem

CYCLE_NS = 1_000_000


def u32(b):
    return int.from_bytes(b, "little")


def main():
    iface, cycles = sys.argv[1], int(sys.argv[2])
    master = pysoem.Master()
    master.open(iface)
    out = {"found": master.config_init(), "slaves": []}
    for s in master.slaves:
        entry = {
            "name": s.name,
            "vendor_id": s.man,
            "product_code": s.id,
            "revision": s.rev,
            "state": s.state,
            "alias": int.from_bytes(s.eeprom_read(4)[:2], "little"),
            "sdo": {
                "vendor_id": u32(s.sdo_read(0x1018, 1)),
                "product_code": u32(s.sdo_read(0x1018, 2)),
                "serial": u32(s.sdo_read(0x1018, 4)),
                "device_type": u32(s.sdo_read(0x1000, 0)),
                "device_name": s.sdo_read(0x1008, 0).decode("ascii"),
                "rated_torque_mnm": u32(s.sdo_read(0x6076, 0)),
                "rx_mapping": [u32(s.sdo_read(0x1600, i)) for i in range(1, 4)],
                "sm_types": list(s.sdo_read(0x1C00, i)[0] for i in range(1, 5)),
            },
        }
        try:
            s.sdo_read(0x5555, 0)
            entry["abort"] = None
        except pysoem.SdoError as e:
            entry["abort"] = e.abort_code
        out["slaves"].append(entry)
    out["io_map_bytes"] = master.config_map()
    # SOEM returns its C boolean (an int): 1 if a SubDevice has DC.
    out["dc"] = bool(master.config_dc())
    for s in master.slaves:
        s.dc_sync(True, CYCLE_NS)
    out["safe_op"] = master.state_check(pysoem.SAFEOP_STATE, 5_000_000)
    out["sizes"] = [[len(s.output), len(s.input)] for s in master.slaves]
    out["expected_wkc"] = master.expected_wkc
    master.state = pysoem.OP_STATE
    master.write_state()
    state = 0
    for _ in range(2000):
        master.send_processdata()
        master.receive_processdata(10_000)
        state = master.state_check(pysoem.OP_STATE, 1_000)
        if state == pysoem.OP_STATE:
            break
    out["op"] = state == pysoem.OP_STATE
    out["al_status_codes"] = [s.al_status for s in master.slaves]
    errors = 0
    next_t = time.monotonic_ns()
    for _ in range(cycles):
        master.send_processdata()
        wkc = master.receive_processdata(10_000)
        if wkc != master.expected_wkc:
            errors += 1
        next_t += CYCLE_NS
        delay = next_t - time.monotonic_ns()
        if delay > 0:
            time.sleep(delay / 1e9)
    out["cycles"] = cycles
    out["wkc_errors"] = errors
    master.state = pysoem.INIT_STATE
    master.write_state()
    master.close()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
