#!/usr/bin/env python3
"""Independent decoding of raw ASTERIX files for radalign's cross-check.

Decodes FILE (concatenated CAT048 / CAT034 data blocks) with the
CroatiaControl decoder (PyPI package `asterix-decoder`, module `asterix`)
and prints one JSON list: per record, the fields radalign decodes, in
physical units as the decoder gives them, plus the list of items present.
tests/asterix_crosscheck.rs compares every field with radalign's decoding.

    asterix_crosscheck.py FILE     decode FILE
    asterix_crosscheck.py --samples  print the decoder's own CAT034/048 sample
                                     files (raw recordings and a pcap capture)

Exit status 3 if the module is missing, so the Rust test can tell.
"""

import json
import sys

try:
    import asterix
except ImportError:
    sys.stderr.write("python module 'asterix' missing: pip install asterix-decoder\n")
    sys.exit(3)


def val(item, name, default=None):
    """The value of field `name` of an item dict, searching nested subfields."""
    if not isinstance(item, dict):
        return default
    if name in item and isinstance(item[name], dict) and "val" in item[name]:
        return item[name]["val"]
    for v in item.values():
        if isinstance(v, dict) and "val" not in v:
            r = val(v, name, None)
            if r is not None:
                return r
    return default


def cat048(rec):
    out = {"cat": 48, "items": sorted(k for k in rec if k.startswith("I") and k[1:].isdigit())}
    if "I010" in rec:
        out["sac"] = val(rec["I010"], "SAC")
        out["sic"] = val(rec["I010"], "SIC")
    if "I140" in rec:
        out["tod"] = val(rec["I140"], "ToD")
    if "I020" in rec:
        d = rec["I020"]
        for f in ("TYP", "SIM", "RDP", "SPI", "RAB"):
            out[f.lower()] = val(d, f)
        # Edition 1.21's table names bit 7 of the first extension "spare";
        # later editions call it ERR. Same bit.
        err = val(d, "ERR")
        if err is None:
            err = val(d, "spare", 0)
        out["err"] = err
        for f in ("TST", "XPP", "ME", "MI", "FOEFRI"):
            out[f.lower()] = val(d, f, 0)
    if "I040" in rec:
        out["rho_nm"] = val(rec["I040"], "RHO")
        out["theta_deg"] = val(rec["I040"], "THETA")
    if "I070" in rec:
        m = rec["I070"]
        out["m3a_v"], out["m3a_g"], out["m3a_l"] = val(m, "V"), val(m, "G"), val(m, "L")
        out["mode3a"] = val(m, "Mode3A")
    if "I090" in rec:
        m = rec["I090"]
        out["fl_v"], out["fl_g"], out["fl"] = val(m, "V"), val(m, "G"), val(m, "FL")
    if "I130" in rec:
        p = rec["I130"]
        for ours, theirs in (("srl_deg", "SRL"), ("srr", "SRR"), ("sam_dbm", "SAM"), ("prl_deg", "PRL"),
                             ("pam_dbm", "PAM"), ("rpd_nm", "RPD"), ("apd_deg", "APD")):
            v = val(p, theirs)
            if v is not None:
                out[ours] = v
    if "I220" in rec:
        out["aa"] = val(rec["I220"], "ACAddr")
    if "I240" in rec:
        out["tid"] = val(rec["I240"], "TId")
    if "I161" in rec:
        out["tn"] = val(rec["I161"], "Tn")
    if "I200" in rec:
        out["gs_kt"] = val(rec["I200"], "CGS")
        out["hdg_deg"] = val(rec["I200"], "CHdg")
    return out


def cat034(rec):
    out = {"cat": 34, "items": sorted(k for k in rec if k.startswith("I") and k[1:].isdigit())}
    if "I010" in rec:
        out["sac"] = val(rec["I010"], "SAC")
        out["sic"] = val(rec["I010"], "SIC")
    if "I000" in rec:
        out["msg_type"] = val(rec["I000"], "MsgTyp")
    if "I030" in rec:
        out["tod"] = val(rec["I030"], "ToD")
    if "I020" in rec:
        out["sector_deg"] = val(rec["I020"], "Azi")
    if "I041" in rec:
        out["rotation_s"] = val(rec["I041"], "RotS")
    if "I120" in rec:
        # The decoder's table rounds the LSB 180/2^23 to 0.00002145767 deg
        # (1e-7 relative): compare the wire integers it stands for.
        lsb = 0.00002145767
        out["lat_raw"] = round(val(rec["I120"], "LAT") / lsb)
        out["lon_raw"] = round(val(rec["I120"], "Lon") / lsb)
    return out


def main():
    if sys.argv[1:] == ["--samples"]:
        names = [f for f in asterix.list_sample_files()
                 if f.endswith(("cat048.raw", "cat034.raw", "cat_034_048.pcap"))]
        print(json.dumps(sorted(names)))
        return 0
    if len(sys.argv) != 2:
        sys.stderr.write(__doc__)
        return 2
    data = open(sys.argv[1], "rb").read()
    out = []
    for rec in asterix.parse(data, verbose=False):
        if rec.get("hexdata") is None and len([k for k in rec if k.startswith("I")]) == 0:
            # The decoder's marker of an undecodable remainder.
            out.append({"cat": rec.get("category"), "error": True})
        elif rec.get("category") == 48:
            out.append(cat048(rec))
        elif rec.get("category") == 34:
            out.append(cat034(rec))
        else:
            out.append({"cat": rec.get("category"), "other": True})
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
