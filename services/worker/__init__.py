"""The Celery worker: executes catalogue jobs by id (``fragcat worker``)."""
