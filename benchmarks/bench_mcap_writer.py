"""The recording's hand-framed MCAP writer against mcap's own ``Writer``, on one run.

    python benchmarks/bench_mcap_writer.py [--duration-s 10]

Both write the same encoded messages (the /boom/state rows encoded from numpy, the observer
rows, /tf), the same metadata and attachment, zstd at the same level, 1 MiB chunks, data and
summary CRCs on, and the result is checked byte for byte. mcap's Writer is given its fastest
path (pre-encoded payloads through ``add_message``; no protobuf serialisation per message).
Prints both times and their ratio (the hand-framed writer is kept only if it is at least 2x
faster). Not a test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import time

import mcap.writer
import numpy as np

from skidsteer.records import recording as rec
from skidsteer.records.run_file import run_metadata
from skidsteer.run.scenarios import resolve
from skidsteer.run.simulation import simulate


def _best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=10.0)
    args = ap.parse_args()
    sc = dataclasses.replace(resolve("raise-lower"), duration_s=args.duration_s)
    run = simulate(sc, 45.0)
    meta = rec._metadata_strings(run_metadata(run))
    atts = {"skidsteer.xml": run.mjcf_xml().encode()}
    boom = rec._validate_columns("boom", rec._BOOM_SPEC, run.boom)
    obs = rec._validate_columns("observer", rec._OBSERVER_SPEC, run.observer)
    tf_ns = rec._t_ns(run.tf_t_s, "tf")
    streams = [
        (
            rec.BOOM_TOPIC,
            "skidsteer.BoomState",
            rec._SKIDSTEER_SCHEMA,
            rec._t_ns(boom["t_s"], "b"),
            rec._encode_rows(rec._BOOM_SPEC, boom, rec.BoomState),
        ),
        (
            rec.OBSERVER_TOPIC,
            "skidsteer.ObserverState",
            rec._SKIDSTEER_SCHEMA,
            rec._t_ns(obs["t_s"], "o"),
            rec._encode_rows(rec._OBSERVER_SPEC, obs, rec.ObserverState),
        ),
        (
            rec.TF_TOPIC,
            "foxglove.FrameTransforms",
            rec._TF_SCHEMA,
            tf_ns,
            rec._encode_tf(tf_ns, list(run.tf_bodies), run.tf_pos, run.tf_quat_wxyz),
        ),
    ]
    t_all = np.concatenate([s[3] for s in streams])
    ch_all = np.concatenate([np.full(len(s[3]), i, np.int64) for i, s in enumerate(streams)])
    row_all = np.concatenate([np.arange(len(s[3]), dtype=np.int64) for s in streams])
    order = np.lexsort((row_all, ch_all, t_all))
    n = len(order)

    def ours() -> bytes:
        fh = io.BytesIO()
        rec._write_mcap(fh, streams, meta, atts, t_all, ch_all, order, 1024 * 1024)
        return fh.getvalue()

    rows = [list(s[4]) if isinstance(s[4], list) else [bytes(r) for r in s[4]] for s in streams]
    msgs = []
    for i in order.tolist():
        c = int(ch_all[i])
        msgs.append((c, int(t_all[i]), rows[c][int(row_all[i])], int(row_all[i])))

    def theirs() -> bytes:
        fh = io.BytesIO()
        zstd = getattr(mcap.writer, "zstandard", None)
        saved = zstd.compress if zstd is not None else None
        if zstd is not None:
            zstd.compress = rec._zstd_compress  # the same level
        try:
            w = mcap.writer.Writer(
                fh, chunk_size=1024 * 1024, compression=rec._COMPRESSION, enable_data_crcs=True
            )
            w.start(profile="", library=rec.LIBRARY)
            schema_ids: dict[str, int] = {}
            ids = []
            for topic, name, data, _, _ in streams:
                if name not in schema_ids:
                    schema_ids[name] = w.register_schema(name=name, encoding="protobuf", data=data)
                ids.append(
                    w.register_channel(
                        topic=topic, message_encoding="protobuf", schema_id=schema_ids[name]
                    )
                )
            w.add_metadata(rec.METADATA_NAME, meta)
            for name, data in atts.items():
                w.add_attachment(
                    log_time=0,
                    create_time=0,
                    name=name,
                    media_type=rec._media_type(name),
                    data=data,
                )
            add = w.add_message
            for c, t, payload, seqno in msgs:
                add(ids[c], t, payload, t, seqno)
            w.finish()
        finally:
            if zstd is not None:
                zstd.compress = saved
        return fh.getvalue()

    a, b = ours(), theirs()
    t_ours, t_theirs = _best(ours), _best(theirs)
    print(f"{n} messages, {len(a) / 1e6:.2f} MB; identical bytes: {a == b}")
    print(f"hand-framed writer   {t_ours * 1e3:8.1f} ms")
    print(f"mcap Writer          {t_theirs * 1e3:8.1f} ms")
    print(f"ratio                {t_theirs / t_ours:8.1f} x")


if __name__ == "__main__":
    main()
