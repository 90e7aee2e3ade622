"""ards_msgs.jar (lcm-gen -j, javac against the lcm wheel's lcm.jar) decodes what Python logs:
FORCE samples written to an LCM log read back by the generated Java class, field by field (the
Java decoder also checks each type's fingerprint). ``ards spy`` puts the jar on lcm-spy's
classpath. Skipped where the build had no JDK."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import lcm
import pytest
from ards import channels
from ards.java_types import NO_JAR, lcm_jar, types_jar

JAVA = shutil.which("java")
JAR = types_jar()
pytestmark = pytest.mark.skipif(
    JAR is None or JAVA is None,
    reason=f"no Java here: {NO_JAR}" if JAR is None else "no `java` on PATH",
)

DECODER = """
import ards_msgs.force_sample_t;
import java.io.EOFException;
import lcm.logging.Log;

public class DecodeForce {
  public static void main(String[] args) throws Exception {
    Log log = new Log(args[0], "r");
    while (true) {
      Log.Event ev;
      try { ev = log.readNext(); } catch (EOFException e) { break; }
      if (!ev.channel.equals(args[1])) continue;
      force_sample_t m = new force_sample_t(ev.data);
      System.out.println(m.utime + " " + m.utime_sample + " " + m.seq + " " + m.raw + " "
          + Double.toHexString(m.volts) + " " + Double.toHexString(m.force_n) + " " + m.status);
    }
  }
}
"""


def test_java_decodes_a_logged_force(tmp_path: Path) -> None:
    Force = channels.message_class("force_sample_t")
    log_path = tmp_path / "force.lcmlog"
    log = lcm.EventLog(str(log_path), "w", overwrite=True)
    sent = []
    for i in range(50):
        m = Force()
        m.utime, m.utime_sample, m.seq = 10**15 + i, 10**15 + i - 3, i
        m.raw, m.volts, m.force_n = -200 + 9 * i, 0.1 * i - 2.5, -0.37 + i / 7
        m.status = Force.STATUS_GAP_BEFORE if i == 17 else 0
        log.write_event(m.utime, "FORCE_javatest", m.encode())
        log.write_event(m.utime, "ARM_STATE_javatest", b"not a force sample")
        sent.append(m)
    log.close()
    src = tmp_path / "DecodeForce.java"
    src.write_text(DECODER)
    cp = f"{JAR}:{lcm_jar()}"
    out = subprocess.run(
        [JAVA, "-cp", cp, str(src), str(log_path), "FORCE_javatest"],
        capture_output=True, text=True, timeout=300, check=True,
    ).stdout.split("\n")  # fmt: skip
    rows = [line.split() for line in out if line.strip()]
    assert len(rows) == len(sent)
    for m, r in zip(sent, rows):
        assert [int(x) for x in r[:4]] == [m.utime, m.utime_sample, m.seq, m.raw]
        assert float.fromhex(r[4]) == m.volts and float.fromhex(r[5]) == m.force_n
        assert int(r[6]) == m.status


def test_the_jar_has_every_registered_type() -> None:
    import zipfile

    names = set(zipfile.ZipFile(JAR).namelist())
    for ch in channels.registry().values():
        assert f"ards_msgs/{ch.type_name}.class" in names


def test_ards_spy_puts_the_jar_on_the_classpath(capsys: pytest.CaptureFixture[str]) -> None:
    from ards.cli import run

    assert run(["spy", "--print-classpath", "--lcm-url", "memq://"]) == 0
    assert str(JAR) in capsys.readouterr().out.strip().split(":")
