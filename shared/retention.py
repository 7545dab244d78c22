"""Retention: plans older than `LVP_RETENTION_DAYS` are removed, artifacts and record alike.

Plan records expire in Redis by their own TTL (set when created); artifacts are swept here, by the creation time
that every plan id carries. RQ's job data expires by `LVP_RESULT_TTL_S` and `LVP_FAILED_TTL_S`.
"""

from datetime import UTC, datetime, timedelta

from shared.ids import created_at
from shared.records import PlanRecords
from shared.store import Store


def sweep(store: Store, records: PlanRecords, days: float, now: datetime | None = None) -> list[str]:
    """Delete every plan created more than `days` ago; returns their ids."""
    cutoff = (now or datetime.now(UTC)) - timedelta(days=days)
    expired = [plan_id for plan_id in store.plan_ids() if created_at(plan_id) < cutoff]
    for plan_id in expired:
        record = records.get(plan_id)
        if record is not None:
            records.delete(record.spec)
        store.delete_plan(plan_id)
    return expired
