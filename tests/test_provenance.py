"""Where a result came from: the machine id that decides which wall-clock times may be divided."""

from __future__ import annotations

from deltaloco.provenance import machine_id


def test_machine_id_reads_the_boot_id_and_is_none_where_there_is_none(tmp_path):
    boot = tmp_path / "boot_id"
    boot.write_text("2b28b611-4618-4bba-a77f-b913593fb3f0\n")
    assert machine_id(boot) == "2b28b611-4618-4bba-a77f-b913593fb3f0"
    assert machine_id(tmp_path / "missing") is None
    boot.write_text("\n")
    assert machine_id(boot) is None
