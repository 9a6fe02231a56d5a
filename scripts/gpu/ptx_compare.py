#!/usr/bin/env python3
"""Are two builds' kernels the same code? Compares named kernels of two PTX files after renaming what does not
change the code: the kernel's own name, its parameter names, branch labels, virtual register numbers, `.loc` lines
and comments (PTX is what ptxas turns into SASS, deterministically). A GPU is not needed, so a refactor of CUDA code
can be shown to leave a kernel unchanged before any device time is spent on it (session 16, bench/NOTES.md v12).

    nvcc -O3 -DNDEBUG -arch=sm_90 --expt-relaxed-constexpr -std=c++17 -I$SRC/include -I$SRC/kernels/cuda \\
         -x cu -ptx $SRC/kernels/cuda/rigid_pairs.cu -o old.ptx          # once per source tree
    scripts/gpu/ptx_compare.py old.ptx new.ptx 'k_rigid_scatterILb1EEEv=k_rigid_scatterILb1EEEv' \\
         'k_rigid_rowsILb1ELb0ELi2ELb0EEEv=k_rigid_rowsILb1ELb0ELi2ELb0ELb0EEEv'

Each pair is OLD=NEW: a substring of a mangled kernel name in each file (a kernel that gained a template parameter
has a new mangled name). Exit 0 when every pair matches, 1 otherwise; the first differing lines are printed.
"""
import difflib
import re
import sys


def entries(path):
    txt = open(path).read()
    out = {}
    for m in re.finditer(r"\.entry (\S+)\(", txt):
        out[m.group(1)] = txt[m.start():txt.find("\n}\n", m.start())]
    return out


def canonical(body, name):
    body = body.replace(name, "K")
    body = re.sub(r"\$L__BB\d+_", "$L__BB_", body)
    body = re.sub(r"callseq \d+", "callseq", body)
    body = re.sub(r"_ZZN\w+", "SHARED", body)  # function-local shared arrays carry the enclosing function's name
    lines = body.splitlines()
    start = next(k for k, l in enumerate(lines) if l.strip() == "{")  # the parameter list may have grown
    lines = [l for l in lines[start:] if not l.strip().startswith((".loc", "//", ".reg"))]
    maps = {}

    def renumber(m):
        seen = maps.setdefault(m.group(1), {})
        return "%" + m.group(1) + seen.setdefault(m.group(2), str(len(seen)))

    return [re.sub(r"%(rd|fd|rs|r|p|f|h)(\d+)", renumber, l) for l in lines]


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    old, new = entries(sys.argv[1]), entries(sys.argv[2])
    ok = True
    for pair in sys.argv[3:]:
        o, n = pair.split("=", 1)
        on, nn = [k for k in old if o in k], [k for k in new if n in k]
        if len(on) != 1 or len(nn) != 1:
            print(f"{pair}: {len(on)} old and {len(nn)} new kernels match; give longer substrings")
            ok = False
            continue
        a, b = canonical(old[on[0]], on[0]), canonical(new[nn[0]], nn[0])
        diff = [l for l in difflib.unified_diff(a, b, lineterm="", n=0) if not l.startswith(("---", "+++", "@@"))]
        print(f"{o}: {len(a)} / {len(b)} lines, {'the same' if not diff else f'{len(diff)} lines differ'}")
        if diff:
            ok = False
            print("\n".join("    " + l for l in diff[:12]))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
