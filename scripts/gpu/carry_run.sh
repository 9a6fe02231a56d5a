# Sourced by the device scripts that run a case over several calls (paper_run.sh, reduced_quick.sh): a run
# directory travels between calls as runs/carry/<name>.tar.gz (carried in) and $OUT/<name>.tar.gz (brought back).

# Unpacks runs/carry/NAME.tar.gz into /tmp when it was carried; prints the --resume argument for claydem then.
carry_unpack() {
  local name=$1
  rm -rf "/tmp/$name"
  if [[ -f $ROOT/runs/carry/$name.tar.gz ]]; then
    tar -xzf "$ROOT/runs/carry/$name.tar.gz" -C /tmp
    echo "--resume /tmp/$name"
  fi
}

# Packs /tmp/NAME into DEST/NAME.tar.gz, without the snapshots when the pack would exceed 15 MB (the device's
# limit on a file brought back is 16 MiB).
carry_pack() {
  local name=$1 dest=$2
  (cd /tmp && tar -czf "$dest/$name.tar.gz" "$name")
  if (( $(stat -c %s "$dest/$name.tar.gz") > 15000000 )); then
    (cd /tmp && tar -czf "$dest/$name.tar.gz" --exclude='snapshot_*' "$name")
  fi
}
