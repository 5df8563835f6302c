"""quiet_warnings: overlapping blocks in threads neither leak warnings nor leave the filters changed."""
import threading
import warnings

import pytest

from uavcvx.quiet import quiet_warnings


def test_overlapping_threads_keep_warnings_quiet_and_restore_the_filters():
    with warnings.catch_warnings():  # this test's own filters: an unsilenced warning raises
        warnings.simplefilter("error")
        before = list(warnings.filters)
        a_in, a_out, b_in = threading.Event(), threading.Event(), threading.Event()
        errors = []

        def first():
            with quiet_warnings():
                a_in.set()
                b_in.wait(5)
            a_out.set()

        def second():
            a_in.wait(5)
            with quiet_warnings():
                b_in.set()
                a_out.wait(5)  # the first thread has left; this one is still inside
                try:
                    warnings.warn("inside the second block", UserWarning)
                except UserWarning as exc:
                    errors.append(exc)

        threads = [threading.Thread(target=first), threading.Thread(target=second)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(10)
        assert not errors, "a warning showed while a thread was still inside quiet_warnings"
        assert warnings.filters == before
        with pytest.raises(UserWarning):
            warnings.warn("after both blocks", UserWarning)


def test_nested_blocks_in_one_thread():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        before = list(warnings.filters)
        with quiet_warnings():
            with quiet_warnings():
                warnings.warn("inner", UserWarning)
            warnings.warn("outer", UserWarning)
        assert warnings.filters == before
        with pytest.raises(UserWarning):
            warnings.warn("after", UserWarning)
