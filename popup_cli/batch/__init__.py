"""Whole folders of panoramas: ``popup run``'s library side.

:mod:`~popup_cli.batch.inputs` finds the panoramas (streamed, never listed all
at once), :mod:`~popup_cli.batch.task` turns one into its output folder
(predict → segment → fit → mesh → preview, written all-or-nothing), and
:mod:`~popup_cli.batch.engines` runs the task on local worker processes or on a
Dask cluster, with resume and a summary.
"""

from popup_cli.batch.engines import run_batch
from popup_cli.batch.inputs import Item, count_items, iter_items
from popup_cli.batch.task import RunOptions, process_item

__all__ = ["run_batch", "Item", "iter_items", "count_items", "RunOptions", "process_item"]
