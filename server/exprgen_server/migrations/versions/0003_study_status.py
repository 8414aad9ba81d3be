"""study status: open, paused or closed

Revision ID: 0003
Revises: 0002

- studies: status, 'open' for existing studies (every study took raters before this column existed).
"""

import sqlalchemy as sa
from alembic import op

revision = '0003'
down_revision = '0002'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('studies') as batch_op:
        batch_op.add_column(sa.Column('status', sa.String(length=10), nullable=False, server_default='open'))
        batch_op.create_check_constraint('ck_studies_status', "status IN ('open', 'paused', 'closed')")


def downgrade() -> None:
    with op.batch_alter_table('studies') as batch_op:
        batch_op.drop_constraint('ck_studies_status', type_='check')
        batch_op.drop_column('status')
