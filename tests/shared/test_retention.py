"""Retention removes old plans (artifacts and record) and keeps recent ones; records carry a TTL."""

from datetime import UTC, datetime, timedelta
from pathlib import Path

from redis import Redis

from shared.ids import created_at, new_id
from shared.queue import plan_chain
from shared.records import PlanRecords, plan_key
from shared.retention import sweep
from shared.schemas.plan import PlanOptions, PlanSpec
from shared.store import LocalStore, Store


def make_plan(records: PlanRecords, store: Store, plan_id: str) -> None:
    spec = PlanSpec(
        id=plan_id,
        owner="o",
        created_at=created_at(plan_id),
        instructions=["x"],
        options=PlanOptions(),
        jobs=plan_chain(1, "none"),
    )
    records.create(spec, artifacts=["input.png"])
    store.put(plan_id, "input.png", b"png")


def test_sweep_removes_plans_once_past_the_retention(redis: Redis, tmp_path: Path) -> None:
    store, records = LocalStore(tmp_path), PlanRecords(redis, ttl_s=30 * 86400)
    first, second = new_id("pl"), new_id("pl")
    make_plan(records, store, first)
    make_plan(records, store, second)
    later = datetime.now(UTC) + timedelta(days=30, hours=1)
    assert sweep(store, records, days=30, now=later - timedelta(hours=2)) == []
    removed = sweep(store, records, days=30, now=later)
    assert sorted(removed) == sorted([first, second])
    assert store.plan_ids() == [] and records.get(first) is None


def test_records_expire_after_the_retention(redis: Redis, tmp_path: Path) -> None:
    records = PlanRecords(redis, ttl_s=7 * 86400)
    plan_id = new_id("pl")
    make_plan(records, LocalStore(tmp_path), plan_id)
    assert 7 * 86400 - 5 <= redis.ttl(plan_key(plan_id)) <= 7 * 86400


def test_ids_carry_their_creation_time() -> None:
    before = datetime.now(UTC)
    plan_id = new_id("pl")
    assert abs((created_at(plan_id) - before).total_seconds()) < 1
